"""The results document: each tool replaces its own section; the README's headline numbers
are the document's."""
import os
import re

from cambada_motion.tools.drills.harness import DrillResult, drill_table
from cambada_motion.tools.results import demote, read_section, write_section

ROOT = os.path.join(os.path.dirname(__file__), '..', '..')
#: A whole figure: digits with an optional decimal part, not inside a longer number.
FIGURE = r'(?<![\d.])\d+(?:\.\d+)?(?![\d]|\.\d)'


def test_a_figure_is_matched_whole():
    assert re.findall(FIGURE, 'x 12.45, 2.41 s and 0.10 / 3.') == ['12.45', '2.41', '0.10', '3']


def test_sections_are_replaced_and_the_rest_kept(tmp_path):
    path = str(tmp_path / 'RESULTS.md')
    write_section(path, 'a', 'A', 'first', ['x'])
    write_section(path, 'b', 'B', 'other', ['y'])
    with open(path, 'a') as f:
        f.write('\nwritten by hand\n')
    write_section(path, 'a', 'A', 'second', ['x'])
    text = open(path).read()
    assert 'second' in read_section(path, 'a') and 'first' not in text
    assert 'other' in read_section(path, 'b') and 'written by hand' in text
    assert text.count('<!-- BEGIN a -->') == 1
    assert demote('# T\n![p](p.png)\n## U') == '## T\n### U'


def test_drill_table():
    ok = DrillResult('x', 'a fault', {'stop_time_s': 0.25}, {'stops': True})
    bad = DrillResult('y', 'another', {}, {'stops': False})
    text = drill_table([ok, bad])
    assert text.startswith('1/2 drills passed')
    assert '| x | a fault | pass | stop_time_s 0.25 | – |' in text
    assert '| y | another | FAIL |  | stops |' in text


def test_readme_headlines_are_in_the_results_document():
    """Every row of the README's headline table names a RESULTS.md section and quotes
    numbers that appear in that section, each as a whole figure (2.4 is not found in
    12.45 or 2.41)."""
    readme = open(os.path.join(ROOT, 'README.md')).read()
    block = readme.split('<!-- headlines -->')[1]
    rows = [r for r in block.splitlines() if r.startswith('| ') and '`' in r.split('|')[3]]
    assert len(rows) >= 5
    path = os.path.join(ROOT, 'RESULTS.md')
    for row in rows:
        _, what, value, section, _ = [c.strip() for c in row.split('|')]
        body = read_section(path, section.strip('`'))
        assert body, f'no section {section} in RESULTS.md'
        figures = set(re.findall(FIGURE, body))
        for number in re.findall(FIGURE, value):
            assert number in figures, f'{what}: {number} is not in RESULTS.md section {section}'
