"""``smc-ros report DIR``: a study's (or a demo's) directory made into one ``report.html``.

For a study directory (``runs.csv`` and ``summary.json``, as ``smc-ros experiment`` writes
them) the summary and every plot are computed again from the rows (``runs.csv``,
``components.csv``, ``graphs.json`` when present), so a hand-edited or partial directory
is reported as its rows say, and older directories get today's plots. For a demo
directory (``summary.json`` and ``samples.csv``) its summary and pictures are reported as
they are. The report embeds every picture (base64 PNG) and has no external reference: one
file to send to a colleague.

``smc-ros report --merge OUT DIR[:POLICY,...] ...`` puts several study directories' rows in
one (:func:`merge`): seeds run on different days or machines, or learners run at other
budgets beside each other for one figure (``docs/results/study1-efficiency/`` is made so).
The summary and plots of ``OUT`` are then computed from the merged rows as above.
"""

import base64
import csv
from dataclasses import fields, replace
import html
import json
import os
import re

from ..perception.observation import RAW_COLOUR_CLASSES, parse_classes
from .protocol import ARENAS, COLUMNS, RunRecord, StudyConfig

POLICY_NAME = re.compile(r'[A-Za-z0-9_-]+')     # a policy's name in a merged study


class ReportError(ValueError):
    """The directory is not a study or demo directory."""


def _rows(path) -> list:
    types = {f.name: f.type for f in fields(RunRecord)}       # int, float or str
    out = []
    with open(path, newline='') as f:
        for r in csv.DictReader(f):
            missing = [c for c in ('seed', 'policy', 'run', 'time_to_goal_s') if c not in r]
            if missing:
                raise ReportError(f'{path} has no column(s) {missing}')
            out.append(RunRecord(**{k: types[k](v) for k, v in r.items()
                                    if k in COLUMNS and v != ''}))
    return out


def regenerate(run_dir) -> dict:
    """The study's summary and plots again from its rows; returns the summary written."""
    from . import plots
    from .summary import summarise
    with open(os.path.join(run_dir, 'summary.json')) as f:
        old = json.load(f)
    study_name = old.get('study')
    rows = _rows(os.path.join(run_dir, 'runs.csv'))
    if not rows:
        raise ReportError(f'{run_dir}/runs.csv has no runs')
    study = StudyConfig(runs=int(old.get('runs', max(r.run for r in rows))),
                        time_limit=float(old.get('time_limit_s', 120.0)),
                        arena=old.get('arena', ARENAS.get(study_name, 'single_object')))
    components = []
    cpath = os.path.join(run_dir, 'components.csv')
    if os.path.exists(cpath):
        with open(cpath, newline='') as f:
            for c in csv.DictReader(f):
                for k in ('seed', 'states', 'links'):
                    c[k] = int(c[k])
                for k in ('affordance', 'reach_probability_30s', 'mean_value'):
                    if k in c:                 # (mean_value: files from before it)
                        c[k] = float(c[k])
                components.append(c)
    summary = summarise(study_name, rows, study, components)
    spath = os.path.join(run_dir, 'graph_stats.csv')
    if study_name == 'ch6-sweep' and os.path.exists(spath):   # Table 6.1, from its rows
        from .protocol import policies_of
        from .summary import table_6_1
        with open(spath, newline='') as f:
            stats = [{k: (v if k == 'policy' else int(v) if k == 'seed' else float(v))
                      for k, v in c.items()} for c in csv.DictReader(f)]
        summary['table_6_1'] = table_6_1(rows, stats, policies_of(study_name, extras=True))
    for key in ('seeds', 'first_seed', 'runs', 'path', 'time_limit_s', 'arena', 'start',
                'start_distance', 'scene', 'camera', 'wall_s', 'vocabulary', 'appearance',
                'learner',
                'merged_from'):
        if key in old:
            summary[key] = old[key]
    with open(os.path.join(run_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    snapshots = {}
    gpath = os.path.join(run_dir, 'graphs.json')
    if os.path.exists(gpath):
        with open(gpath) as f:
            snapshots = json.load(f)
    plots.plot_study(study_name, rows, snapshots, run_dir, study)
    if components:
        plots.affordance_figure(components, os.path.join(run_dir, 'affordances.png'),
                                study_name)
    return summary


def _source(spec: str):
    """'DIR' or 'DIR:POLICY,...' -> (DIR, {policy: its name in the merge} or None); a policy
    written ``POLICY=NAME`` is renamed, so that one policy run under two configurations (two
    studies' ``categories``, say) can stand side by side in one merged study."""
    head, sep, tail = spec.rpartition(':')
    if sep and head and not os.path.isdir(spec) and os.path.isdir(head):
        wanted = {}
        for item in (p.strip() for p in tail.split(',')):
            if not item:
                continue
            policy, eq, name = (x.strip() for x in item.partition('='))
            name = name if eq else policy
            if not policy or not POLICY_NAME.fullmatch(name):
                raise ReportError(f'{spec}: {item!r} is not POLICY or POLICY=NAME (a name of '
                                  f'letters, digits, _ and -)')
            wanted[policy] = name
        if not wanted:
            raise ReportError(f'{spec}: no policy after the colon')
        return head, wanted
    return spec, None


# the floor-colour settings before 2026-12-25, when a summary recorded them only if set
# (smc_ros/perception/floor_colour.py: the perception node's defaults then)
_SPACE, _BALANCE = parse_classes(RAW_COLOUR_CLASSES)
OLD_FLOOR_COLOURS = {'floor_colour_balance': _BALANCE, 'floor_colour_classes': _SPACE}


def _setting(summary: dict, key: str, default):
    """A summary's ``key``, or the ``default`` it was run at when it names none; for
    ``appearance`` the floor-colour settings a study with a vocabulary left unsaid were
    OLD_FLOOR_COLOURS."""
    value = summary.get(key, default)
    if key == 'appearance' and summary.get('vocabulary') is not None:
        value = {**OLD_FLOOR_COLOURS, **(value or {})}
    return value


def merge(out_dir, sources) -> dict:
    """The rows of several study directories in ``out_dir`` (each source ``DIR`` or
    ``DIR:POLICY,...`` for only those policies, ``POLICY=NAME`` renaming one), its summary
    and plots computed from them;
    returns the summary. The first source's study names the merged one. Refused with a
    :class:`ReportError`: fewer than two sources, ``out_dir`` among them, a source that is
    not a study directory or lacks a policy asked for, sources of other time limits,
    arenas, starts or scenes (their times would not compare), and a (seed, policy, run) in
    two sources."""
    from .summary import row_order, write_csv, write_tables
    if len(sources) < 2:
        raise ReportError('--merge needs at least two study directories')
    rows, components, stats, snapshots, seen, used = [], [], [], {}, {}, []
    first = None
    for spec in sources:
        d, wanted = _source(spec)
        if os.path.abspath(d) == os.path.abspath(out_dir):
            raise ReportError(f'{d} is the output directory; merge into a new one')
        for name in ('summary.json', 'runs.csv'):
            if not os.path.exists(os.path.join(d, name)):
                raise ReportError(f'{d} has no {name}: not a study directory')
        with open(os.path.join(d, 'summary.json')) as f:
            old = json.load(f)
        first = first or old
        for key, default in (('time_limit_s', 120.0), ('arena', None), ('start', 'random'),
                             ('start_distance', [0.8, 1.4]), ('scene', 'random'),
                             ('camera', 'fixed'), ('appearance', {})):
            # a summary from before a setting existed was run at its default; only an
            # arena left unsaid is unknown
            this, that = _setting(old, key, default), _setting(first, key, default)
            if this != that and None not in (this, that):
                raise ReportError(f'{d} was run with {key} {this}, {sources[0]} with '
                                  f'{that}: their times do not compare')
        words = (old.get('vocabulary') or {}).get('words'), \
            (first.get('vocabulary') or {}).get('words')
        if None not in words and words[0] != words[1]:    # unrecorded before 2026-12-18
            raise ReportError(f'{d} quantised with the vocabulary {words[0]}, {sources[0]} '
                              f'with {words[1]}: their states are words of different '
                              f'vocabularies')
        got = [r for r in _rows(os.path.join(d, 'runs.csv'))
               if wanted is None or r.policy in wanted]
        missing = sorted(set(wanted or ()) - {r.policy for r in got})
        if missing:
            raise ReportError(f'{d} has no runs of {missing}')
        if wanted:
            got = [replace(r, policy=wanted[r.policy]) for r in got]
        for r in got:
            key = (r.seed, r.policy, r.run)
            if key in seen:
                raise ReportError(f'{d} and {seen[key]} both have seed {r.seed}, '
                                  f'{r.policy}, run {r.run}')
            seen[key] = d
        rows.extend(got)
        # the source's policy names -> their names here
        rename = wanted or {p: p for p in {r.policy for r in got}}
        for name, into in (('components.csv', components), ('graph_stats.csv', stats)):
            if os.path.exists(os.path.join(d, name)):
                with open(os.path.join(d, name), newline='') as f:
                    into.extend(dict(c, policy=rename[c['policy']])
                                for c in csv.DictReader(f) if c['policy'] in rename)
        gpath = os.path.join(d, 'graphs.json')
        if os.path.exists(gpath):
            with open(gpath) as f:
                for k, v in json.load(f).items():
                    policy, sep, run = k.rpartition('_run')
                    if sep and policy in rename:
                        snapshots.setdefault(f'{rename[policy]}_run{run}', v)
        used.append(spec)
    study_name = first.get('study')
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, 'runs.csv'), sorted(rows, key=row_order(study_name)))
    write_tables(out_dir, components, stats)
    with open(os.path.join(out_dir, 'graphs.json'), 'w') as f:
        json.dump(dict(sorted(snapshots.items())), f)
    seeds = sorted({r.seed for r in rows})
    head = {'study': study_name, 'seeds': len(seeds), 'first_seed': seeds[0],
            'runs': max(r.run for r in rows),
            'time_limit_s': first.get('time_limit_s', 120.0), 'path': first.get('path'),
            'merged_from': used}
    if first.get('arena'):
        head['arena'] = first['arena']
    head['start'] = first.get('start', 'random')
    head['start_distance'] = first.get('start_distance', [0.8, 1.4])
    head['scene'] = first.get('scene', 'random')
    head['camera'] = first.get('camera', 'fixed')
    if first.get('vocabulary'):
        head['vocabulary'] = first['vocabulary']
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(head, f, indent=2)
    return regenerate(out_dir)


def _table(d: dict) -> str:
    cells = []
    for k, v in d.items():
        if isinstance(v, float):
            v = f'{v:.4g}'
        elif isinstance(v, dict):
            v = ', '.join(f'{a}: {b:.4g}' if isinstance(b, float) else f'{a}: {b}'
                          for a, b in v.items())
        cells.append(f'<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>')
    return '<table>' + ''.join(cells) + '</table>'


def _blocks_table(policies: dict) -> str:
    """The learning curve by block (``by_block`` of every policy) as one table: a row per
    block of runs, for each policy the goals of its rows and their mean time."""
    curves = {name: p['by_block'] for name, p in policies.items() if p.get('by_block')}
    if not curves:
        return ''
    spans = sorted({tuple(b['runs']) for blocks in curves.values() for b in blocks})
    head = ''.join(f'<th>{html.escape(name)}: reached</th><th>mean time (s)</th>'
                   for name in curves)
    rows = []
    for span in spans:
        cells = []
        for blocks in curves.values():
            b = next((b for b in blocks if tuple(b['runs']) == span), None)
            cells.append('<td></td><td></td>' if b is None else
                         f'<td>{b["reached"]}/{b["of"]}</td><td>{b["mean_time_s"]:.1f}</td>')
        rows.append(f'<tr><th>runs {span[0]}-{span[1]}</th>{"".join(cells)}</tr>')
    return ('<h2>Learning curve by block (all seeds)</h2><table><tr><th></th>'
            f'{head}</tr>{"".join(rows)}</table>')


def write_report(run_dir) -> str:
    """Regenerate (a study) and write ``run_dir/report.html``; returns its path."""
    if not os.path.isdir(run_dir):
        raise ReportError(f'{run_dir} is not a directory')
    if not os.path.exists(os.path.join(run_dir, 'summary.json')):
        raise ReportError(f'{run_dir} has no summary.json: not a study or demo directory')
    is_study = os.path.exists(os.path.join(run_dir, 'runs.csv'))
    if is_study:
        summary = regenerate(run_dir)
        title = f'smc_ros study {summary.get("study")}'
    else:
        with open(os.path.join(run_dir, 'summary.json')) as f:
            summary = json.load(f)
        title = 'smc_ros demo run'
    parts = [f'<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}'
             '</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}'
             'table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;'
             'padding:3px 8px;text-align:left;font-size:13px}img{max-width:100%}</style>'
             f'</head><body><h1>{html.escape(title)}</h1>'
             f'<p>{html.escape(os.path.abspath(run_dir))}</p>']
    if is_study:
        if 'criteria' in summary:
            parts.append('<h2>Criteria</h2>' + _table(summary['criteria']))
        parts.append(_blocks_table(summary.get('policies', {})))
        for policy, p in summary.get('policies', {}).items():
            rest = {k: v for k, v in p.items() if k != 'by_block'}
            parts.append(f'<h2>{html.escape(policy)}</h2>' + _table(rest))
        extra = {k: v for k, v in summary.items() if k not in ('criteria', 'policies')}
        parts.append('<h2>Run</h2>' + _table(extra))
    else:
        parts.append('<h2>Summary</h2>' + _table(summary))
    pictures = sorted(p for p in os.listdir(run_dir) if p.endswith('.png'))
    first = [p for p in ('learning_curves.png', 'affordances.png') if p in pictures]
    for name in first + [p for p in pictures if p not in first]:
        with open(os.path.join(run_dir, name), 'rb') as f:
            data = base64.b64encode(f.read()).decode('ascii')
        parts.append(f'<h3>{html.escape(name)}</h3><img alt="{html.escape(name)}" '
                     f'src="data:image/png;base64,{data}">')
    parts.append('</body></html>')
    out = os.path.join(run_dir, 'report.html')
    with open(out, 'w') as f:
        f.write('\n'.join(parts))
    return out


def main(argv) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog='smc-ros report', description='regenerate the summary '
                                 'and plots of a study directory and write report.html')
    ap.add_argument('run_dir', nargs='+', help='a study directory (smc-ros experiment --out) '
                    'or a demo run directory; with --merge, the study directories to merge, '
                    'each DIR or DIR:POLICY,... for only those policies (POLICY=NAME: '
                    'renamed NAME here, to set one policy run two ways side by side)')
    ap.add_argument('--merge', metavar='OUT', default=None,
                    help="put the directories' rows in OUT (a new directory) and report on it")
    args = ap.parse_args(argv)
    if args.merge is None and len(args.run_dir) > 1:
        ap.error('one directory at a time; several are merged with --merge OUT')
    try:
        if args.merge is not None:
            merge(args.merge, args.run_dir)
        path = write_report(args.merge or args.run_dir[0])
    except (ReportError, OSError, KeyError, ValueError) as exc:
        ap.error(str(exc))
    print(path)
    return 0
