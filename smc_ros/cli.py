"""``smc-ros``: the command-line front end.

    smc-ros demo [--duration S] [--out DIR] ...   the one-process ROS loop with its run dir
    smc-ros experiment STUDY --seeds N --out DIR [--runs R] [--time-limit S]
                       [--params-file YAML] [--set learner.NAME=VALUE ...]
                       [--workers N | --scheduler tcp://HOST:PORT] [--path fast|ros]
                       [--resume]                 a Ch.4-7 study (local processes, a
                                                  Dask cluster, or through the ROS nodes)
    smc-ros report DIR                            a study's summary and plots again, and
                                                  one self-contained DIR/report.html
    smc-ros report --merge OUT DIR[:POLICY[=NAME],...] DIR ...
                                                  several studies' rows in one directory
    smc-ros bag record --out DIR [--duration S] [--topics T ...] [--storage mcap|sqlite3]
    smc-ros bag play DIR [--rate R] [--topics T ...] [--remap FROM:=TO ...]
                                                  rosbag2 bags without ros2cli
    smc-ros bag learn BAG --model FILE [--params-file YAML]
                                                  learn from a bag offline, no ROS graph
    smc-ros posmdp record --out BAG --vocabulary FILE [--seed S] [--duration S]
                       [--policy random|smdp|sequence] a bag of the natural arena with the
                                                  ground-truth view label of every frame
    smc-ros posmdp evaluate BAG [BAG ...] --vocabulary FILE --out DIR
                                                  Ch.7: the state estimators on the bags,
                                                  precision/recall against the labels
    smc-ros posmdp compare --base DIR [DIR ...] --new DIR [DIR ...] [--out FILE]
                                                  two evaluations of the same bags, paired
    smc-ros posmdp pool DIR [DIR ...] --out DIR   evaluations of different bags as one
    smc-ros train-vocabulary --out FILE [--images N] [--words V] [--width W --height H]
                             [--keypoint centroid|box_centre] [--max-span F]
                                                  vocabulary + Chow-Liu tree from the
                                                  natural arena (views no study uses)
    smc-ros train-cooccurrence --vocabulary FILE [--drives N] [--frames F]
                                                  add the category co-occurrence counts
                                                  (learner.similarity: cooccurrence)
    smc-ros word-purity --vocabulary FILE [--poses N] [--width W --height H]
                                                  how distinctive each object's words are
                                                  (simulator truth; docs/studies.md)
"""

import os
import sys

COMMANDS = ('demo', 'experiment', 'report', 'bag', 'posmdp', 'train-vocabulary',
            'train-cooccurrence', 'word-purity')


def main(argv=None):
    try:
        code = _main(argv)
        sys.stdout.flush()              # here, where a closed pipe is caught, not at exit
        return code
    except BrokenPipeError:             # 'smc-ros --help | head': the reader left; say nothing
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


def _main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(__doc__.strip())
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd == 'demo':
        from smc_ros.studies import demo
        demo.main(rest)
        return 0
    if cmd == 'experiment':
        return experiment(rest)
    if cmd == 'report':
        from smc_ros.studies import report
        return report.main(rest)
    if cmd == 'train-vocabulary':
        return train_vocabulary(rest)
    if cmd == 'train-cooccurrence':
        return train_cooccurrence(rest)
    if cmd == 'word-purity':
        return word_purity(rest)
    if cmd == 'bag':
        return bag(rest)
    if cmd == 'posmdp':
        return posmdp(rest)
    print(f'smc-ros: unknown command {cmd!r}; commands: {", ".join(COMMANDS)}', file=sys.stderr)
    return 2


def experiment(argv) -> int:
    import argparse
    import json

    from smc_ros.studies.protocol import (
        ARENAS,
        CAMERAS,
        SCENES,
        STARTS,
        STUDIES,
        StudyConfig,
        learner_config,
    )
    from smc_ros.studies.runner import SchedulerError, check_pretrained, run_study
    ap = argparse.ArgumentParser(prog='smc-ros experiment',
                                 description='run a thesis study (Ch.4-7) in simulation')
    ap.add_argument('study', choices=STUDIES, help='which study (docs/studies.md)')
    ap.add_argument('--seeds', type=int, default=10, help='whole studies, one per seed (10)')
    ap.add_argument('--first-seed', type=int, default=0,
                    help='seed of the first study; seeds run first..first+N-1 (0)')
    ap.add_argument('--out', required=True, help='output directory')
    ap.add_argument('--runs', type=int, default=20, help='runs per study (20)')
    ap.add_argument('--time-limit', type=float, default=120.0, help='seconds per run (120)')
    ap.add_argument('--arena', default=None, help="the arena (default: the study's own: "
                    'single_object for Ch.4, multi_object for ch5-distributed, '
                    'multi_object_cyan for ch5-bootstrap, natural for Ch.6 and Ch.7)')
    ap.add_argument('--start', choices=STARTS, default='random',
                    help="where each run starts: 'random' pose (default), or "
                    "'marker_ahead' (the marker --start-distance ahead, in view: the "
                    'approach alone)')
    ap.add_argument('--start-distance', default='0.8,1.4', metavar='LOW,HIGH',
                    help="--start marker_ahead: the marker's distance from the robot's axle, "
                    'drawn between the two (m; 0.8,1.4)')
    ap.add_argument('--scene', choices=SCENES, default='random',
                    help="where each run puts the objects: anew every run (default), or "
                    "'fixed': every run of a seed in that seed's scene, only the robot's start "
                    'drawn anew')
    ap.add_argument('--camera', choices=CAMERAS, default='fixed',
                    help="the camera's exposure and white balance: 'fixed' (default), or "
                    "'auto': each image brought to one mean brightness and a new white "
                    "balance each run (every channel's gain within +-15%%), as a camera "
                    'left on auto does')
    ap.add_argument('--workers', type=int, default=None, help='processes (all cores)')
    ap.add_argument('--scheduler', metavar='ADDRESS', default=None,
                    help='run the jobs on this dask.distributed scheduler (tcp://host:8786) '
                    'instead of local processes; the same rows either way')
    ap.add_argument('--scheduler-timeout', type=float, default=30.0,
                    help='seconds to wait for the scheduler to answer (30)')
    ap.add_argument('--path', choices=('fast', 'ros'), default='fast',
                    help='fast: world and learner in lock-step; ros: through the nodes')
    ap.add_argument('--real-time-factor', type=float, default=4.0,
                    help='--path ros: simulated seconds per wall second (4)')
    ap.add_argument('--pretrained', metavar='DIR', default='',
                    help="ch5-bootstrap: take the red marker's models from this "
                    'ch5-distributed output directory instead of pretraining them')
    ap.add_argument('--vocabulary', metavar='FILE', default='',
                    help='ch6 studies: the vocabulary (smc-ros train-vocabulary); default: '
                    'trained into the output directory first')
    ap.add_argument('--params-file', help='take the learner_node learner.* parameters '
                    'from this ROS 2 parameter file (e.g. config/sim.yaml)')
    ap.add_argument('--set', action='append', default=[], metavar='learner.NAME=VALUE',
                    help='override one learner parameter (after --params-file), or one '
                    'perception parameter as appearance.NAME=VALUE; repeatable')
    ap.add_argument('--policies', default='', metavar='A,B',
                    help="only these of the study's policies (default: all of them); "
                    "ch4-study1 also has dqn and dqn_image, the deep baseline (pip install "
                    "'.[baselines]')")
    ap.add_argument('--resume', action='store_true',
                    help='continue a study that stopped part-way: the jobs already finished '
                    'in OUT/jobs/ with the same settings are taken from there, the rest run')
    args = ap.parse_args(argv)
    try:
        policies = select_policies(args.study, args.policies)
        arena = args.arena or ARENAS.get(args.study, 'single_object')
        study = StudyConfig(runs=args.runs, time_limit=args.time_limit, arena=arena,
                            start=args.start, scene=args.scene, camera=args.camera,
                            start_distance=_pair('--start-distance', args.start_distance))
        if args.seeds < 1:
            raise ValueError(f'--seeds must be at least 1, got {args.seeds}')
        learner = learner_overrides(args.params_file, args.set)
        learner_config(learner)
        appearance = appearance_overrides(args.set)
        check_pretrained(args.study, args.pretrained, args.seeds, args.first_seed)
    except (ValueError, OSError) as exc:
        ap.error(str(exc))
    if args.path == 'ros':
        if learner or appearance:
            ap.error('--params-file/--set apply to the fast path; for --path ros set the '
                     'learner and perception node parameters')
        if args.scheduler:
            ap.error('--scheduler is for the fast path; --path ros runs in this process')
    if args.workers is not None and args.workers < 1:
        ap.error(f'--workers must be at least 1, got {args.workers}')
    try:
        if args.path == 'ros':
            summary = run_study(args.study, args.seeds, args.out, study, args.workers,
                                args.first_seed, ros_real_time_factor=args.real_time_factor,
                                policies=policies, resume=args.resume)
        else:
            summary = run_study(args.study, args.seeds, args.out, study, args.workers,
                                args.first_seed, learner=learner, scheduler=args.scheduler,
                                policies=policies,
                                scheduler_timeout=args.scheduler_timeout,
                                pretrained=args.pretrained, vocabulary=args.vocabulary,
                                resume=args.resume, appearance=appearance)
    except SchedulerError as exc:
        print(f'smc-ros experiment: error: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(summary.get('criteria', summary), indent=2))
    return 0


def select_policies(study, text):
    """The policies named in ``text`` ('a,b'), in the study's order; None for all."""
    from smc_ros.studies.protocol import policies_of
    names = [p.strip() for p in text.split(',') if p.strip()]
    if not names:
        return None
    known = policies_of(study, extras=True)
    unknown = [p for p in names if p not in known]
    if unknown:
        raise ValueError(f'--policies: {study} has no policy {unknown}; it has {list(known)}')
    from smc_ros.studies.protocol import DEEP_POLICIES
    if set(names) & set(DEEP_POLICIES.get(study, ())):
        from smc_ros.studies.deep_baseline import MISSING, available
        if not available():
            raise ValueError(MISSING)
    return tuple(p for p in known if p in names)


def _pair(option, text) -> tuple:
    """Two numbers from 'LOW,HIGH' (a ValueError naming ``option`` otherwise)."""
    try:
        low, high = (float(x) for x in text.split(','))
    except ValueError:
        raise ValueError(f'{option} wants LOW,HIGH (two numbers), got {text!r}') from None
    return low, high


def learner_overrides(params_file, settings) -> dict:
    """LearnerConfig overrides from a parameter file's ``learner_node`` ``learner.*`` keys
    and then ``learner.NAME=VALUE`` strings (values parsed as YAML scalars)."""
    import yaml

    from smc_ros.config import load_node_params
    out = {}
    if params_file:
        params = load_node_params(params_file, 'learner_node')
        out.update({k[len('learner.'):]: v for k, v in params.items()
                    if k.startswith('learner.')})
        for k in ('policy', 'seed'):      # a study sets these itself
            out.pop(k, None)
    for item in settings:
        key, sep, value = item.partition('=')
        if key.startswith('appearance.') and sep and value:
            continue                       # appearance_overrides' (below)
        if not sep or not key.startswith('learner.') or not value:
            raise ValueError(f'--set wants learner.NAME=VALUE or appearance.NAME=VALUE, '
                             f'got {item!r}')
        out[key[len('learner.'):]] = yaml.safe_load(value)
    return out


def appearance_overrides(settings) -> dict:
    """AppearanceConfig overrides (the perception node's ``appearance.*`` parameters) from
    ``appearance.NAME=VALUE`` strings, validated."""
    import dataclasses

    import yaml

    from smc_ros.perception.appearance import AppearanceConfig
    out = {}
    for item in settings:
        key, sep, value = item.partition('=')
        if key.startswith('appearance.') and sep and value:
            out[key[len('appearance.'):]] = yaml.safe_load(value)
    known = {f.name for f in dataclasses.fields(AppearanceConfig)}
    unknown = sorted(set(out) - known)
    if unknown:
        raise ValueError(f'unknown appearance parameter(s) {unknown}; known: {sorted(known)}')
    AppearanceConfig(**out)
    return out


def bag(argv) -> int:
    import argparse
    import json

    from smc_msg_bridge import bag as rosbag
    ap = argparse.ArgumentParser(prog='smc-ros bag', description='record or play a rosbag2 '
                                 'bag (ROS_DOMAIN_ID and discovery from the environment)')
    sub = ap.add_subparsers(dest='verb', required=True)
    rec = sub.add_parser('record', help='record topics into a new bag directory')
    rec.add_argument('--out', required=True, help='bag directory to create')
    rec.add_argument('--duration', type=float, default=10.0, help='wall seconds (10)')
    rec.add_argument('--topics', nargs='+', default=list(rosbag.DEFAULT_TOPICS),
                     help='topics to record (camera, camera_info, ir_bump, odom, cmd_vel, '
                     '/clock)')
    rec.add_argument('--storage', choices=rosbag.STORAGES, default='mcap',
                     help='rosbag2 storage plugin (mcap)')
    rec.add_argument('--discovery-timeout', type=float, default=10.0,
                     help='seconds to wait for the topics to appear (10)')
    pl = sub.add_parser('play', help='publish a bag with its recorded timing')
    pl.add_argument('bag', help='bag directory')
    pl.add_argument('--rate', type=float, default=1.0, help='playback speed factor (1)')
    pl.add_argument('--topics', nargs='+', default=None, help='only these (default all)')
    pl.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                    help='publish a recorded topic under another name')
    pl.add_argument('--subscriber-timeout', type=float, default=10.0,
                    help='seconds to wait for a subscriber before playing (10)')
    le = sub.add_parser('learn', help='learn from a bag offline (no ROS graph): what a '
                        'replay into perception and the learner teaches, into a model file')
    le.add_argument('bag', help='bag directory, or a .mcap/.db3 file')
    le.add_argument('--model', required=True, help='SQLite model file to create or continue')
    le.add_argument('--params-file', default='config/sim.yaml',
                    help='perception_node and learner_node parameters (config/sim.yaml)')
    le.add_argument('--image-topic', default='/camera/image_raw', help='camera topic')
    le.add_argument('--beam-topic', default='/ir_bump', help='IR beam topic')
    args = ap.parse_args(argv)
    log = lambda line: print(f'smc-ros bag: {line}', file=sys.stderr)      # noqa: E731
    try:
        if args.verb == 'record':
            counts = rosbag.record(args.out, args.topics, args.duration, args.storage,
                                   args.discovery_timeout, log=log)
        elif args.verb == 'learn':
            from smc_ros.models.model_store import ModelFileError
            from smc_ros.studies.offline import learn_from_bag
            try:
                counts = learn_from_bag(args.bag, args.model, args.params_file,
                                        args.image_topic, args.beam_topic, log=log)
            except (ModelFileError, ValueError, OSError) as exc:
                raise rosbag.BagError(str(exc)) from None
        else:
            remap = {}
            for item in args.remap:
                src, sep, dst = item.partition(':=')
                if not sep or not src or not dst:
                    raise rosbag.BagError(f'--remap wants FROM:=TO, got {item!r}')
                remap[src] = dst
            counts = rosbag.play(args.bag, args.topics, args.rate, remap,
                                 args.subscriber_timeout, log=log)
    except rosbag.BagError as exc:
        print(f'smc-ros bag: error: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(counts, indent=2))
    return 0


def posmdp(argv) -> int:
    import argparse
    import json

    from tqdm import tqdm

    from smc_msg_bridge.bag import BagError
    ap = argparse.ArgumentParser(prog='smc-ros posmdp', description='Ch.7: bags with ground '
                                 'truth, and the POSMDP state estimators scored on them')
    sub = ap.add_subparsers(dest='verb', required=True)
    rec = sub.add_parser('record', help='drive the simulated robot and write a bag with a '
                         'ground-truth label per frame (/sim/view_label)')
    rec.add_argument('--out', required=True, help='bag directory to create')
    rec.add_argument('--vocabulary', required=True,
                     help='vocabulary file (smc-ros train-vocabulary) the driving learner uses')
    rec.add_argument('--seed', type=int, default=0, help='start pose and learner seed (0)')
    rec.add_argument('--duration', type=float, default=300.0, help='simulated seconds (300)')
    from smc_ros.studies.posmdp_eval import POLICIES
    rec.add_argument('--policy', choices=POLICIES, default='random',
                     help='random (exploring) or smdp (acting toward the beam) on the POSMDP, '
                     'or sequence (a fixed cycle: a full turn left, forward 2 s, a full turn '
                     'right, backward 2 s; docs/studies.md)')
    rec.add_argument('--arena', default='natural', choices=natural_arenas(),
                     help='arena (natural)')
    rec.add_argument('--camera-rate', type=float, default=10.0, help='frames per second (10)')
    ev = sub.add_parser('evaluate', help='standard vs recursive Bayes and the other '
                        'conditions on the bags; conditions.csv, summary.json and plots')
    ev.add_argument('bags', nargs='+', help='bags made by smc-ros posmdp record')
    ev.add_argument('--vocabulary', required=True, help='the vocabulary the bags are '
                    'perceived with')
    ev.add_argument('--out', required=True, help='output directory')
    ev.add_argument('--workers', type=int, default=None, help='processes (all cores)')
    ev.add_argument('--conditions', default='', metavar='PATTERNS',
                    help='score only the conditions whose names match these comma-separated '
                    "shell patterns, e.g. 'standard+loc-mean_field-*,recursive+loc-mean_field-*' "
                    '(all of them)')
    cmp_ = sub.add_parser('compare', help='two evaluations of the same bags (say, with two '
                          'vocabularies): new minus base, bag by bag, per condition')
    cmp_.add_argument('--base', nargs='+', required=True, help='evaluation folders (pooled)')
    cmp_.add_argument('--new', nargs='+', required=True, help='evaluation folders (pooled)')
    cmp_.add_argument('--out', default=None, help='also write the comparison to this .json')
    pool = sub.add_parser('pool', help='evaluations of different bags scored as one (the '
                          'means and every criterion over all their bags)')
    pool.add_argument('dirs', nargs='+', help='evaluation folders of smc-ros posmdp evaluate')
    pool.add_argument('--out', required=True, help='output folder (conditions.csv, '
                      'summary.json, plots)')
    args = ap.parse_args(argv)
    from smc_ros.studies import posmdp_eval
    if args.verb == 'pool':
        try:
            out = posmdp_eval.pool_evaluations(args.dirs, args.out)
        except (ValueError, OSError) as exc:
            print(f'smc-ros posmdp pool: {exc}', file=sys.stderr)
            return 1
        print(json.dumps({'conditions': out['conditions'], 'criteria': out['criteria'],
                          'pooled_from': out['pooled_from']}, indent=2))
        return 0
    if args.verb == 'compare':
        try:
            out = posmdp_eval.compare_evaluations(args.base, args.new)
            if args.out:
                with open(args.out, 'w') as f:
                    json.dump(out, f, indent=2)
        except (ValueError, OSError) as exc:
            print(f'smc-ros posmdp compare: {exc}', file=sys.stderr)
            return 1
        print(json.dumps(out, indent=2))
        return 0
    if not os.path.isfile(args.vocabulary):
        ap.error(f'--vocabulary {args.vocabulary}: no such file')
    try:
        if args.verb == 'record':
            with tqdm(desc='recording', unit='frame', file=sys.stderr) as bar:
                def tick(i, n):
                    bar.total = n
                    bar.update(i - bar.n)
                out = posmdp_eval.record_bag(args.out, args.vocabulary, args.seed,
                                             args.duration, args.policy, args.arena,
                                             args.camera_rate, progress=tick)
        else:
            patterns = [p.strip() for p in args.conditions.split(',') if p.strip()]
            out = posmdp_eval.evaluate_bags(args.bags, args.vocabulary, args.out,
                                            args.workers, patterns=patterns)
            out = {'conditions': out['conditions'], 'criteria': out['criteria'],
                   'objects': out['objects']}
    except (BagError, ValueError, OSError) as exc:
        print(f'smc-ros posmdp: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(out, indent=2))
    return 0


def natural_arenas() -> tuple:
    """The simulator's arenas whose views an appearance vocabulary is made from."""
    from smc_sim.arenas import ARENAS
    return tuple(a for a in ARENAS if a.startswith('natural'))


def _camera_size_args(ap):
    ap.add_argument('--width', type=int, default=None,
                    help="view width (default: the simulated camera's, 160)")
    ap.add_argument('--height', type=int, default=None, help='view height (default 120)')


def _check_camera_size(ap, args):
    if (args.width is None) != (args.height is None) or \
            (args.width is not None and min(args.width, args.height) < 16):
        ap.error('give --width and --height together, each at least 16')


def train_vocabulary(argv) -> int:
    import argparse
    import json

    from tqdm import tqdm

    from smc_ros.studies.vocabulary import train_from_arena as train
    ap = argparse.ArgumentParser(prog='smc-ros train-vocabulary',
                                 description='train a vocabulary and Chow-Liu tree')
    ap.add_argument('--out', required=True, help='output file (.npz)')
    ap.add_argument('--images', type=int, default=100, help='arena poses (2 views each)')
    ap.add_argument('--words', type=int, default=1000, help='vocabulary size')
    _camera_size_args(ap)
    ap.add_argument('--arena', default='natural', choices=natural_arenas(),
                    help='the arena whose views it learns from (natural)')
    from smc_ros.perception.appearance import BORDERS, KEYPOINTS, KeypointConfig
    ap.add_argument('--keypoint', default=KeypointConfig.keypoint, choices=KEYPOINTS,
                    help="where a region's keypoint goes (recorded in the file; "
                    f'{KeypointConfig.keypoint})')
    ap.add_argument('--max-span', type=float, default=KeypointConfig.max_span,
                    help='drop regions whose box spans more than this fraction of the '
                    f'image width or height (recorded in the file; {KeypointConfig.max_span})')
    ap.add_argument('--border', default=KeypointConfig.border, choices=BORDERS,
                    help="keypoints within ORB's patch (--patch) of the image edge: dropped "
                    '(drop) or described on the image mirrored out (pad) (recorded in the '
                    f'file; {KeypointConfig.border})')
    ap.add_argument('--patch', type=int, default=KeypointConfig.patch,
                    help="ORB's patch size in px, which is also how near the image edge a "
                    f'keypoint is described (recorded in the file; {KeypointConfig.patch})')
    from smc_ros.studies.vocabulary import COOCCURRENCE_DRIVES
    ap.add_argument('--cooccurrence-drives', type=int, default=COOCCURRENCE_DRIVES,
                    help='short drives whose tracked features give the category '
                    f'co-occurrence counts ({COOCCURRENCE_DRIVES}; 0: none)')
    args = ap.parse_args(argv)
    if args.images < 1 or args.words < 2 or args.cooccurrence_drives < 0:
        ap.error('need --images >= 1, --words >= 2 and --cooccurrence-drives >= 0')
    _check_camera_size(ap, args)
    try:
        keypoints = KeypointConfig(args.keypoint, args.max_span, args.border, args.patch)
    except ValueError as exc:
        ap.error(str(exc))
    try:                    # the output's folder made (or refused) before the views are drawn
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    except OSError as exc:
        ap.error(f'--out {args.out}: {exc.strerror}')
    with tqdm(total=2 * args.images, desc='views', unit='img', file=sys.stderr) as bar:
        try:
            summary = train(args.out, args.images, args.words, progress=bar.update,
                            width=args.width, height=args.height, arena=args.arena,
                            keypoints=keypoints)
        except ValueError as exc:
            ap.error(str(exc))
    if args.cooccurrence_drives:
        summary['cooccurrence'] = _cooccurrence(ap, args.out, args.cooccurrence_drives,
                                                20, args.width, args.height, args.arena)
    print(json.dumps(summary, indent=2))
    return 0


def _cooccurrence(ap, vocabulary, drives, frames, width, height, arena) -> dict:
    from tqdm import tqdm

    from smc_ros.studies.vocabulary import cooccurrence_from_arena
    with tqdm(total=drives, desc='drives', unit='drive', file=sys.stderr) as bar:
        try:
            return cooccurrence_from_arena(vocabulary, drives, frames, width, height, arena,
                                           progress=bar.update)
        except ValueError as exc:
            ap.error(str(exc))


def train_cooccurrence(argv) -> int:
    import argparse
    import json

    from smc_ros.studies.vocabulary import COOCCURRENCE_DRIVES
    ap = argparse.ArgumentParser(
        prog='smc-ros train-cooccurrence',
        description='count which vocabulary words one tracked feature falls into from frame '
        'to frame, on short drives of the natural arena no study uses, and write the counts '
        'into the vocabulary file (learner.similarity: cooccurrence; docs/algorithms.md '
        'section 10)')
    ap.add_argument('--vocabulary', required=True, help='vocabulary file (.npz), rewritten')
    ap.add_argument('--drives', type=int, default=COOCCURRENCE_DRIVES,
                    help=f'drives, each one motion held from a random pose '
                    f'({COOCCURRENCE_DRIVES})')
    ap.add_argument('--frames', type=int, default=20, help='frames a drive (20)')
    _camera_size_args(ap)
    ap.add_argument('--arena', default='natural', choices=natural_arenas(),
                    help='the arena to drive in (natural)')
    args = ap.parse_args(argv)
    if args.drives < 1 or args.frames < 2:
        ap.error('need --drives >= 1 and --frames >= 2')
    _check_camera_size(ap, args)
    if not os.path.isfile(args.vocabulary):
        ap.error(f'no vocabulary file {args.vocabulary} (smc-ros train-vocabulary)')
    out = _cooccurrence(ap, args.vocabulary, args.drives, args.frames, args.width,
                        args.height, args.arena)
    print(json.dumps(out, indent=2))
    return 0


def word_purity(argv) -> int:
    import argparse
    import json

    from tqdm import tqdm

    from smc_ros.studies.vocabulary import word_purity as purity
    ap = argparse.ArgumentParser(prog='smc-ros word-purity',
                                 description="how distinctive each object's words are in "
                                 'the natural arena (features labelled by simulator truth)')
    ap.add_argument('--vocabulary', required=True, help='vocabulary file (.npz)')
    ap.add_argument('--poses', type=int, default=300, help='random poses, two views each')
    ap.add_argument('--width', type=int, default=160, help='image width (the studies: 160)')
    ap.add_argument('--height', type=int, default=120, help='image height (120)')
    ap.add_argument('--min-count', type=int, default=5,
                    help='sightings on an object for a word to count as one of its (5)')
    ap.add_argument('--arena', default='natural', choices=natural_arenas(),
                    help='the arena to render (natural)')
    args = ap.parse_args(argv)
    if args.poses < 1 or args.min_count < 1:
        ap.error('need --poses >= 1 and --min-count >= 1')
    if not os.path.isfile(args.vocabulary):
        ap.error(f'no vocabulary file {args.vocabulary} (smc-ros train-vocabulary)')
    with tqdm(total=args.poses, desc='poses', unit='pose', file=sys.stderr) as bar:
        try:
            out = purity(args.vocabulary, args.poses, args.width, args.height,
                         args.min_count, progress=bar.update, arena=args.arena)
        except ValueError as exc:
            ap.error(str(exc))
    print(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
