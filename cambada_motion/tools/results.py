"""The results document (``RESULTS.md``): what ``experiment``, ``benchmark`` and
``fault_drill`` measured, each tool writing its own section when given ``--results FILE``.

A section lies between ``<!-- BEGIN name -->`` and ``<!-- END name -->``; a tool replaces
its section and leaves the rest of the file (other tools' sections, text written by
hand) as it is, so the document always holds what the last run of each tool printed.
"""
from __future__ import annotations

import datetime
import os
import re
import shlex
import sys


def _markers(name: str) -> tuple[str, str]:
    return f'<!-- BEGIN {name} -->', f'<!-- END {name} -->'


def write_section(path: str, name: str, title: str, body: str, argv=None) -> None:
    """Replaces (or appends) section ``name`` of the results document ``path``."""
    begin, end = _markers(name)
    prog = os.path.basename(sys.argv[0]) or name
    cmd = ' '.join(shlex.quote(a) for a in [prog, *(sys.argv[1:] if argv is None else argv)])
    stamp = datetime.datetime.now().isoformat(timespec='minutes')
    text = (f'{begin}\n## {title}\n\n*Written by `{cmd}` on {stamp}, on a machine with '
            f'{os.cpu_count()} cores.*\n\n{body.strip()}\n{end}')
    old = ''
    if os.path.exists(path):
        with open(path) as f:
            old = f.read()
    pattern = re.compile(re.escape(begin) + r'.*?' + re.escape(end), re.S)
    if pattern.search(old):
        new = pattern.sub(lambda _: text, old)
    else:
        head = old.rstrip() + '\n\n' if old.strip() else '# cambada_motion: measured results\n\n'
        new = head + text + '\n'
    with open(path, 'w') as f:
        f.write(new if new.endswith('\n') else new + '\n')


def read_section(path: str, name: str) -> str:
    """The body of section ``name`` ('' if the document or section is missing)."""
    begin, end = _markers(name)
    if not os.path.exists(path):
        return ''
    with open(path) as f:
        m = re.search(re.escape(begin) + r'(.*?)' + re.escape(end), f.read(), re.S)
    return m.group(1) if m else ''


def demote(markdown: str, levels: int = 1, drop_images: bool = True) -> str:
    """Headings one level down (a report inside a section), images left out (they live
    beside the report, not beside the results document)."""
    out = []
    for line in markdown.splitlines():
        if drop_images and line.startswith('!['):
            continue
        if line.startswith('#'):
            line = '#' * levels + line
        out.append(line)
    return re.sub(r'\n{3,}', '\n\n', '\n'.join(out))
