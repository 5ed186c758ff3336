"""Run a study: its jobs on a local process pool (the default), a Dask cluster, or the ROS path.

* ``ch4-study1``: reach the grasp position (goal: IR beam broken) over ``runs`` runs from
  an empty model; policies ``smdp``, ``qlearning`` and ``random`` from the same start poses.
* ``ch4-study2``: a second goal (marker centred low in the image: the pre-grasp view),
  learned from an empty model (``smdp_fresh``) against the study-1 model reopened from its
  SQLite file with the new goal (``smdp_reused``).
* ``ch4-study3``: avoidance (penalty on entering states with the marker in view or the
  beam broken; nothing terminal), ``smdp`` against ``random``; runs last the time limit.
* ``ch5-distributed``: the beam goal in ``multi_object``, the distributed SMDP against the
  combinatorial one; ``components.csv`` holds every component's affordance.
* ``ch5-bootstrap``: a cyan marker's first 5 runs, learned from nothing (``fresh``) against a
  distributed model learned with the red marker and bootstrapped (``bootstrapped``); the red
  marker's model is pretrained here, or taken from a ch5-distributed run (``pretrained``).
* ``ch6-appearance``: the beam goal in the ``natural`` arena on appearance states
  (``smdp``, ``qlearning``, ``random``); a vocabulary is trained first into
  ``out_dir/vocabulary.npz`` from views no run uses, unless one is given.
* ``ch7-posmdp``: the same goal and arena, the SMDP acting on the POSMDP's MAP state
  (``learner.model: posmdp``) against random on the same states.

A study is a list of independent :class:`~.protocol.Job` s (one per seed and policy), so where
they run changes nothing in what they compute: the rows are sorted the same way and written
by :func:`.summary.write_study` whichever scheduler ran them. ``scheduler`` is the address of
a ``dask.distributed`` scheduler (``tcp://host:8786``) whose workers have smc_ros installed;
their model files go to ``out_dir/models`` on the worker's file system (share it to keep them).

**Finished jobs are kept.** Each job's result is written to ``out_dir/jobs/`` as soon as it
is back (:func:`save_job`), whichever scheduler ran it, so a study stopped part-way (killed,
a power cut, a job that failed) loses only its unfinished jobs: ``resume=True``
(``smc-ros experiment ... --resume``) takes every job already there whose study, seed,
policy and settings are those asked for, and runs the rest. A file that does not load, or
holds a job with other settings, is reported and its job run again.
"""

from dataclasses import asdict
import os
import pickle
import sys
import time
from typing import Optional

from .protocol import (
    DEEP_POLICIES,
    LABEL_POLICIES,
    SCENE_FAST_ONLY,
    STUDIES,
    Job,
    StudyConfig,
    learner_config,
    policies_of,
    runs_per_job,
)
from .summary import write_study

_QUEUE = None
JOB_FORMAT = 1            # the layout of a file in out_dir/jobs/


def _progress():
    if _QUEUE is not None:
        _QUEUE.put(1)


def die_with_parent():
    """On Linux, end this process when its parent ends: a study killed with SIGTERM or
    SIGKILL (not Ctrl-C, which reaches the whole process group) would otherwise leave its
    pool workers computing jobs nobody will collect."""
    if not sys.platform.startswith('linux'):
        return
    import ctypes
    import signal
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:              # the parent went before the call took effect
        os._exit(1)


def _init_worker(queue):
    global _QUEUE
    die_with_parent()
    _QUEUE = queue


def _pool_job(job):
    from .fast_path import run_fast_job
    return run_fast_job(job, progress=_progress)


def job_file(job) -> str:
    """Where a finished job's result is kept: ``out_dir/jobs/<study>-seed<s>-<policy>.pkl``."""
    return os.path.join(job.out_dir, 'jobs',
                        f'{job.study_name}-seed{job.seed}-{job.policy}.pkl')


def save_job(job, result):
    """Keep ``result`` of ``job`` (written whole or not at all: a temporary file renamed)."""
    path = job_file(job)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f'{path}.{os.getpid()}.tmp'
    with open(tmp, 'wb') as f:
        pickle.dump({'format': JOB_FORMAT, 'job': job, 'result': result}, f)
    os.replace(tmp, path)


def load_job(job):
    """The kept result of ``job``, or None (with the reason on stderr) if there is none
    usable: no file, one that does not load, or one written for other settings."""
    path = job_file(job)
    if not os.path.exists(path):
        return None
    try:
        with open(path, 'rb') as f:
            kept = pickle.load(f)
        if kept.get('format') != JOB_FORMAT:
            raise ValueError(f"format {kept.get('format')!r}, this version reads {JOB_FORMAT}")
        same = kept['job'] == job
    except Exception as exc:        # a truncated or foreign file: run the job again
        print(f'resume: {path} does not load ({exc}); running the job again', file=sys.stderr)
        return None
    if not same:
        print(f'resume: {path} was run with other settings; running the job again',
              file=sys.stderr)
        return None
    return kept['result']


def run_local(jobs, workers, bar, on_done=None) -> list:
    """The jobs on a pool of ``workers`` spawned processes; progress after every run;
    ``on_done(job, result)`` in this process as each job comes back."""
    import multiprocessing as mp
    ctx = mp.get_context('spawn')
    queue = ctx.Queue()
    with ctx.Pool(workers, initializer=_init_worker, initargs=(queue,)) as pool:
        pending = [pool.apply_async(_pool_job, (job,)) for job in jobs]
        waiting = set(range(len(jobs)))
        while waiting or not queue.empty():
            try:
                bar.update(queue.get(timeout=0.5))
            except Exception:
                pass
            for i in sorted(waiting):
                if pending[i].ready():
                    waiting.discard(i)
                    if on_done is not None and pending[i].successful():
                        on_done(jobs[i], pending[i].get())
        return [p.get() for p in pending]


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be used (not installed, unreachable, a job failed there)."""


def run_dask(jobs, address, bar, timeout=30.0, on_done=None) -> list:
    """The jobs on the Dask cluster at ``address``; progress after every job;
    ``on_done(job, result)`` here as each job comes back."""
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise SchedulerError('--scheduler needs dask.distributed: pip install '
                             '"smc_ros[cluster]" (or distributed)') from exc
    from .fast_path import run_fast_job
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f'no Dask scheduler at {address!r}: {exc}') from exc
    with client:
        futures = [client.submit(run_fast_job, job, pure=False,
                                 key=f'smc-{job.study_name}-seed{job.seed}-{job.policy}-'
                                     f'{os.getpid()}-{time.monotonic_ns()}-{i}')
                   for i, job in enumerate(jobs)]
        by_key = {f.key: job for f, job in zip(futures, jobs)}
        for done in as_completed(futures):
            if done.status == 'error':
                raise SchedulerError(f'job {done.key} failed on the cluster: '
                                     f'{done.exception()!r}')
            if on_done is not None:
                on_done(by_key[done.key], done.result())
            bar.update(runs_per_job(by_key[done.key]))
        return client.gather(futures)


def check_pretrained(study_name, pretrained, seeds, first_seed):
    """``pretrained`` (a ch5-distributed output directory) holds a model for every seed."""
    if not pretrained:
        return
    if study_name != 'ch5-bootstrap':
        raise ValueError('--pretrained is for ch5-bootstrap')
    for s in range(first_seed, first_seed + seeds):
        f = os.path.join(pretrained, 'models', f'ch5-seed{s}.sqlite')
        if not os.path.isfile(f):
            raise ValueError(f'--pretrained {pretrained}: no model for seed {s} ({f}); '
                             f'run ch5-distributed with these seeds first')


def run_study(study_name, seeds, out_dir, study=StudyConfig(), workers=None, first_seed=0,
              ros_real_time_factor=None, learner=None, scheduler=None,
              scheduler_timeout=30.0, pretrained='', vocabulary='', policies=None,
              resume=False, appearance=None) -> dict:
    """Run ``seeds`` whole studies; write runs.csv, plots and summary.json to ``out_dir``.

    ``learner`` overrides LearnerConfig defaults (see :func:`.protocol.learner_config`); the
    summary records the learner configuration used. ``appearance`` overrides the
    perception's AppearanceConfig (the perception node's ``appearance.*``); the summary
    records them, and with a vocabulary the floor-colour settings whether overridden or
    not. Study 2 also writes
    ``pretrain_runs.csv``: the study-1 runs that built each seed's reused model.

    With ``ros_real_time_factor`` the runs go through the ROS nodes (``ros_path``), one
    after another in this process; otherwise on the fast path, on ``workers`` local
    processes or, with ``scheduler``, on that Dask cluster (given up on, with
    :class:`SchedulerError`, if not reached in ``scheduler_timeout`` seconds).
    ``policies`` runs only those of the study's policies (all by default). Every job's
    result is kept in ``out_dir/jobs/`` as it finishes; with ``resume`` the jobs kept there
    for the same settings are taken instead of run (module doc).
    """
    from tqdm import tqdm
    if study_name not in STUDIES:
        raise ValueError(f'study must be one of {STUDIES}, got {study_name!r}')
    if seeds < 1:
        raise ValueError(f'--seeds must be at least 1, got {seeds}')
    cfg = learner_config(learner)          # refuse a bad override before any work
    unknown = sorted(set(policies or ()) - set(policies_of(study_name, extras=True)))
    if unknown:
        raise ValueError(f'{study_name} has no policy {unknown}; it has '
                         f'{list(policies_of(study_name, extras=True))}')
    if set(policies or ()) & set(DEEP_POLICIES.get(study_name, ())):
        from .deep_baseline import MISSING, available
        if ros_real_time_factor is not None:
            raise ValueError('the deep baseline runs on the fast path only')
        if not available():
            raise ValueError(MISSING)
    ros = ros_real_time_factor is not None
    if ros and (learner or appearance):
        raise ValueError('learner and appearance overrides are for the fast path; the ROS '
                         'path reads the learner and perception node parameters')
    from ..perception.appearance import AppearanceConfig
    AppearanceConfig(**(appearance or {}))      # a bad one refused before any work
    if ros and study.scene != 'random':
        raise ValueError(SCENE_FAST_ONLY)
    if ros and scheduler:
        raise ValueError('the ROS path runs in this process; --scheduler is for the fast path')
    if ros and set(policies or ()) & set(LABEL_POLICIES):
        raise ValueError("the view-label control reads the simulator's view label, which "
                         'the learner node does not: run it on the fast path')
    # the view-label control perceives nothing: it needs no vocabulary
    words = not policies or not set(policies) <= set(LABEL_POLICIES)
    os.makedirs(out_dir, exist_ok=True)
    overrides = tuple(sorted((learner or {}).items()))
    check_pretrained(study_name, pretrained, seeds, first_seed)
    if study_name.startswith(('ch6', 'ch7')) and not vocabulary and words:
        vocabulary = os.path.join(out_dir, 'vocabulary.npz')
        if not os.path.exists(vocabulary):        # views of the arena no study run uses
            from .vocabulary import COOCCURRENCE_DRIVES, train_from_arena
            print(f'training a vocabulary into {vocabulary} (smc-ros train-vocabulary)',
                  file=sys.stderr)
            # 300 views at the camera's size: ~5,000 descriptors for 500 words
            train_from_arena(vocabulary, n_images=150, n_words=500, arena=study.arena,
                             cooccurrence_drives=COOCCURRENCE_DRIVES)
    described = describe_vocabulary(vocabulary)      # a broken file refused before any job
    if described is not None:
        # the floor-colour settings the learners see, defaults included: the defaults
        # changed on 2026-12-25 (floor_colour.py), so a summary or a kept job that left
        # them unsaid would not say which it ran with
        effective = AppearanceConfig(**(appearance or {}))
        appearance = {'floor_colour_balance': effective.floor_colour_balance,
                      'floor_colour_classes': effective.floor_colour_classes,
                      **(appearance or {})}
    if study_name.startswith(('ch6', 'ch7')) and cfg.similarity == 'cooccurrence' and \
            cfg.t_i < 1.0 and (described or {}).get('cooccurrence_frame_pairs') is None:
        raise ValueError(f'learner.similarity cooccurrence: the vocabulary {vocabulary} '
                         f'has no co-occurrence counts (smc-ros train-cooccurrence '
                         f'--vocabulary FILE adds them)')
    jobs = [Job(study_name, s, p, study, os.path.abspath(out_dir), overrides,
                os.path.abspath(pretrained) if pretrained else '',
                os.path.abspath(vocabulary) if vocabulary else '',
                tuple(sorted((appearance or {}).items())))
            for s in range(first_seed, first_seed + seeds)
            for p in (policies or policies_of(study_name))]
    t0 = time.monotonic()
    kept = {i: r for i, r in enumerate(load_job(j) for j in jobs) if r is not None} \
        if resume else {}
    todo = [j for i, j in enumerate(jobs) if i not in kept]
    if resume:
        print(f'resume: {len(kept)} of {len(jobs)} jobs already done in '
              f'{os.path.join(out_dir, "jobs")}; running {len(todo)}', file=sys.stderr)
    else:
        print(f'each finished job is kept in {os.path.join(out_dir, "jobs")}; if the study '
              'stops part-way, run the same command with --resume', file=sys.stderr)
    total = sum(runs_per_job(j) for j in todo)
    desc = study_name + (' (ros)' if ros else '')
    with tqdm(total=total, desc=desc, unit='run', file=sys.stderr) as bar:
        if not todo:
            ran = []
        elif ros:
            from .ros_path import run_jobs_ros
            ran = run_jobs_ros(todo, study, ros_real_time_factor,
                               progress=lambda: bar.update(1), on_done=save_job)
        elif scheduler:
            ran = run_dask(todo, scheduler, bar, scheduler_timeout, on_done=save_job)
        else:
            ran = run_local(todo, workers or min(len(todo), os.cpu_count() or 1), bar,
                            on_done=save_job)
    results = [kept.get(i) for i in range(len(jobs))]
    fresh = iter(ran)
    results = [r if r is not None else next(fresh) for r in results]
    return write_study(study_name, results, out_dir, study, seeds, first_seed, t0,
                       path='ros' if ros else 'fast', learner=None if ros else cfg,
                       resumed=len(kept), vocabulary=described, appearance=appearance)


def describe_vocabulary(path) -> Optional[dict]:
    """What a summary records of the vocabulary a study's learners quantised with: its file,
    its words' digest (the one a model file is bound to), its keypoint placement and how
    many frame pairs its co-occurrence counts came from (None: it has none)."""
    if not path:
        return None
    from ..models.appearance_states import vocabulary_fingerprint
    from ..perception.appearance import VocabularyFile
    v = VocabularyFile.load(path)
    return {'file': os.path.abspath(path), 'words': vocabulary_fingerprint(v.words),
            **asdict(v.keypoints),          # keypoint, max_span, border
            'cooccurrence_frame_pairs': None if v.cooccurrence is None
            else v.cooccurrence.frames}
