"""Prints the parameter and topic tables of docs/reference.md from the code (the single source)."""
import msg_defs
from cambada_motion.nodes import agent_params as agent
from cambada_motion.nodes import fake_odometry_params as fake_odometry
from cambada_motion.nodes import hwcomm_params as hwcomm

print('| topic | type | frame | unit | what |\n|---|---|---|---|---|')
for t in msg_defs.ALL_TOPICS:
    print(f'| `{t.name}` | {t.type_name} | {t.frame or "-"} | {t.unit} | {t.description} |')
print('\n| action | type | what |\n|---|---|---|')
a = msg_defs.NAVIGATE_TO_POSE
print(f'| `{a.name}` | {a.type_name} | {a.description} |')
for name, mod in (('agent', agent), ('hwcomm', hwcomm), ('fake_odometry', fake_odometry)):
    print(f'\n#### {name}\n\n| parameter | default | range | what |\n|---|---|---|---|')
    for p in mod.PARAMS:
        rng = ' / '.join(p.choices) if p.choices else (
            f'[{p.lo:g}, {p.hi:g}]' if p.lo is not None else '-')
        d = p.default
        if isinstance(d, list):
            d = '[' + ', '.join(f'{x:.4f}' for x in d) + ']'
        ro = ' (read-only)' if p.read_only else ''
        print(f'| `{p.name}` | `{d}` | {rng} | {p.description}{ro} |')
