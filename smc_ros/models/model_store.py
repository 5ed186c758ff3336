"""The learned model in SQLite: one small transaction per decision epoch.

Schema (version 1)::

    meta(key TEXT PRIMARY KEY, value TEXT)     schema_version, kind, actions (JSON), r_state
    states(id INTEGER PRIMARY KEY, v, x, y, h) prototypes; x, y NULL when v = 0
    links(src, action, dst, n, y)              PRIMARY KEY (src, action, dst)
    epochs(k INTEGER PRIMARY KEY, t, episode, src, action, dst, tau)   the experience log

Every epoch writes the states created since the last commit, the updated link and the
epoch row in one transaction (WAL journal, synchronous=NORMAL: durable when the process
dies; an OS crash or power cut may lose the last epochs), so a process killed at any
moment leaves every earlier epoch on disk. Checkpoints of the WAL are taken by
:meth:`ModelStore.checkpoint` between decisions, not inside them. An existing file opens
to continue learning, or to plan for another goal (the model is goal-free: goals live in
configuration). A file that is not an SQLite database, fails its integrity check, or has
another schema version or kind is refused with :class:`ModelFileError` and never written
to. No pickle anywhere.
"""

import glob
import json
import math
import os
import re
import sqlite3

from .experience_graph import ExperienceGraph, Prototype

SCHEMA_VERSION = 1
KIND = 'smc_ros.generative_smdp'
_SQLITE_MAGIC = b'SQLite format 3\x00'


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ModelFileError(ValueError):
    """The model file cannot be used; it has been left untouched."""


class ModelStore:
    def __init__(self, path: str, conn: sqlite3.Connection):
        self.path = path
        self._conn = conn
        self._saved_states = conn.execute('SELECT COUNT(*) FROM states').fetchone()[0]

    # --- opening ---------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str, actions, r_state: float):
        """Open ``path`` (creating it if missing); return (store, graph with its contents).

        A new file is built under a temporary name and renamed into place only once its
        schema is committed, so a process killed while creating it leaves no half-made model
        behind (a file with no tables at all, from an interrupted creation by an older
        version, holds nothing learned and is built afresh). A directory, a missing folder
        or a file that cannot be written is refused before anything is learned."""
        actions = tuple(actions)
        if os.path.isdir(path):
            raise ModelFileError(f'{path} is a directory, not a model file')
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise ModelFileError(f'the folder of the model file {path} does not exist')
        exists = os.path.exists(path) and os.path.getsize(path) > 0
        if exists:
            with open(path, 'rb') as f:
                if f.read(16) != _SQLITE_MAGIC:
                    raise ModelFileError(f'{path} is not an smc_ros model (not an SQLite '
                                         f'database); refusing to use or overwrite it')
            if cls._blank(path):
                exists = False
        if not exists:
            cls._create_file(path, actions, r_state)
        try:
            conn = sqlite3.connect(path, isolation_level=None)
            # check everything before anything could write to the file
            ok = conn.execute('PRAGMA quick_check').fetchone()[0]
            if ok != 'ok':
                raise ModelFileError(f'{path} is corrupt ({ok}); refusing to use it')
            graph = cls._load(path, conn, actions)
            conn.execute('PRAGMA journal_mode=WAL')
            conn.execute('PRAGMA synchronous=NORMAL')
            # checkpoints (the WAL copied back into the database, with an fsync) are taken
            # off the decision path by checkpoint(); this is only the backstop
            conn.execute('PRAGMA wal_autocheckpoint=20000')
            cls._touch(path, conn)
        except sqlite3.DatabaseError as exc:
            raise ModelFileError(f'{path} cannot be read as an smc_ros model: {exc}') from None
        return cls(path, conn), graph

    @staticmethod
    def _blank(path) -> bool:
        """True for an SQLite file (with its WAL) that holds no table at all."""
        try:
            conn = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
            try:
                return conn.execute('SELECT COUNT(*) FROM sqlite_master').fetchone()[0] == 0
            finally:
                conn.close()
        except sqlite3.DatabaseError:
            return False                  # the full checks say what is wrong with it

    @classmethod
    def _create_file(cls, path, actions, r_state):
        for stale in glob.glob(glob.escape(path) + '.creating-*'):
            m = re.search(r'\.creating-(\d+)(-journal|-wal|-shm)?$', stale)
            if m and not _alive(int(m.group(1))):
                os.remove(stale)          # left by a creation that was killed
        tmp = f'{path}.creating-{os.getpid()}'
        for leftover in (tmp, tmp + '-journal'):
            if os.path.exists(leftover):
                os.remove(leftover)
        try:
            conn = sqlite3.connect(tmp, isolation_level=None)
            try:
                cls._create(conn, actions, r_state)
            finally:
                conn.close()
            os.replace(tmp, path)
            for suffix in ('-wal', '-shm'):          # of the blank file it replaced
                if os.path.exists(path + suffix):
                    os.remove(path + suffix)
        except OSError as exc:
            raise ModelFileError(f'cannot create the model file {path}: {exc}') from None
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)

    @staticmethod
    def _touch(path, conn):
        """Record the opening (and so find out now, not at the first epoch, whether the
        file can be written)."""
        try:
            conn.execute('BEGIN IMMEDIATE')
            conn.execute("INSERT OR REPLACE INTO meta VALUES ('last_opened', "
                         "strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))")
            conn.execute('COMMIT')
        except sqlite3.OperationalError as exc:
            if conn.in_transaction:
                conn.execute('ROLLBACK')
            raise ModelFileError(f'{path} cannot be written ({exc}): learning would be lost; '
                                 f'make it writable or choose another model_path') from None

    @staticmethod
    def _create(conn, actions, r_state):
        tables = (
            'CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL)',
            'CREATE TABLE states(id INTEGER PRIMARY KEY, v INTEGER NOT NULL, x REAL, y REAL, '
            'h INTEGER NOT NULL)',
            'CREATE TABLE links(src INTEGER NOT NULL, action INTEGER NOT NULL, '
            'dst INTEGER NOT NULL, n INTEGER NOT NULL, y REAL NOT NULL, '
            'PRIMARY KEY (src, action, dst))',
            'CREATE TABLE epochs(k INTEGER PRIMARY KEY, t REAL NOT NULL, '
            'episode INTEGER NOT NULL, src INTEGER, action INTEGER, dst INTEGER, tau REAL)',
        )
        conn.execute('BEGIN IMMEDIATE')
        for sql in tables:
            conn.execute(sql)
        conn.executemany('INSERT INTO meta VALUES (?, ?)', [
            ('schema_version', str(SCHEMA_VERSION)), ('kind', KIND),
            ('actions', json.dumps(list(actions))), ('r_state', repr(float(r_state)))])
        conn.execute('COMMIT')

    @staticmethod
    def _load(path, conn, actions):
        try:
            meta = dict(conn.execute('SELECT key, value FROM meta'))
        except sqlite3.DatabaseError:
            raise ModelFileError(f'{path} is an SQLite file but not an smc_ros model '
                                 f'(no meta table); refusing to use it') from None
        if meta.get('kind') != KIND:
            raise ModelFileError(f'{path} holds a {meta.get("kind")!r} model, expected {KIND}')
        if meta.get('schema_version') != str(SCHEMA_VERSION):
            raise ModelFileError(f'{path} has schema version {meta.get("schema_version")}, '
                                 f'this smc_ros reads version {SCHEMA_VERSION}')
        stored = tuple(json.loads(meta['actions']))
        if stored != actions:
            raise ModelFileError(f'{path} was learned with actions {list(stored)}, the '
                                 f'learner is configured with {list(actions)}')
        graph = ExperienceGraph(stored, float(meta['r_state']))
        for i, (sid, v, x, y, h) in enumerate(conn.execute(
                'SELECT id, v, x, y, h FROM states ORDER BY id')):
            if sid != i:
                raise ModelFileError(f'{path}: state ids are not contiguous (missing {i})')
            graph.add_state(Prototype(int(v), math.nan if x is None else x,
                                      math.nan if y is None else y, int(h)))
        for src, a, dst, n, y in conn.execute('SELECT src, action, dst, n, y FROM links'):
            if not (0 <= src < graph.num_states and 0 <= dst < graph.num_states
                    and 0 <= a < len(stored) and n > 0):
                raise ModelFileError(f'{path}: invalid link ({src}, {a}, {dst}, n={n})')
            graph.set_link(src, a, dst, n, y)
        return graph

    # --- writing ---------------------------------------------------------------------------

    def commit_epoch(self, graph: ExperienceGraph, link, k: int, t: float, episode: int,
                     tau: float = None):
        """Write new states, link ``link`` (an index into the graph, or None) and epoch k
        (which lasted ``tau`` seconds)."""
        new = graph.prototypes[self._saved_states:]
        c = self._conn
        c.execute('BEGIN IMMEDIATE')
        try:
            c.executemany('INSERT INTO states VALUES (?, ?, ?, ?, ?)', [
                (self._saved_states + i, p.v, None if not p.v else p.x,
                 None if not p.v else p.y, p.h) for i, p in enumerate(new)])
            if link is not None:
                src, act, dst = int(graph.src[link]), int(graph.act[link]), int(graph.dst[link])
                n, y = int(graph.n[link]), float(graph.y[link])
                c.execute('INSERT INTO links VALUES (?, ?, ?, ?, ?) ON CONFLICT(src, action, '
                          'dst) DO UPDATE SET n = excluded.n, y = excluded.y',
                          (src, act, dst, n, y))
                c.execute('INSERT INTO epochs VALUES (?, ?, ?, ?, ?, ?, ?)',
                          (k, t, episode, src, act, dst, tau))
            c.execute('COMMIT')
        except BaseException:
            c.execute('ROLLBACK')
            raise
        self._saved_states += len(new)

    def checkpoint(self):
        """Copy the write-ahead log into the database file (call between decisions: at the
        end of an episode, or from a timer). Committed epochs are durable without it."""
        self._conn.execute('PRAGMA wal_checkpoint(PASSIVE)')

    def num_epochs(self) -> int:
        return self._conn.execute('SELECT COUNT(*) FROM epochs').fetchone()[0]

    def close(self):
        self._conn.close()


def read_links(path: str) -> dict:
    """{(src, action, dst): (n, y)} of a model file (for tests and tools). Opening replays a
    WAL left by a killed writer, as any reader would; nothing else is written."""
    if not os.path.exists(path):
        raise ModelFileError(f'no model file at {path}')
    conn = sqlite3.connect(path)
    try:
        return {(s, a, d): (n, y) for s, a, d, n, y in
                conn.execute('SELECT src, action, dst, n, y FROM links')}
    finally:
        conn.close()
