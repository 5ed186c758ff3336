"""The learned model in SQLite: one small transaction per decision epoch.

Schema (version 3)::

    meta(key TEXT PRIMARY KEY, value TEXT)    schema_version, kind, model, actions (JSON),
                                              r_state, last_opened
    components(name TEXT PRIMARY KEY, r_state REAL)   '' is the single (Ch.4) model; the
                                              distributed model's are hue<k> (Ch.5)
    states(component, id, v, x, y, h, r)      prototypes; x, y NULL when v = 0; r the
                                              state's own radius, NULL for the component's
                                              r_state; PRIMARY KEY (component, id)
    links(component, src, action, dst, n, y)  PRIMARY KEY (component, src, action, dst)
    epochs(k, component, t, episode, src, action, dst, tau)   the experience log, one row per
                                              component that recorded a link at epoch k
    decisions(k INTEGER PRIMARY KEY, winner)  the distributed model: who steered at epoch k

and a model's own tables beside its graph (MODEL_TABLES): an appearance model's features and
state visits; a POSMDP's generators, word positions, frame-rate transitions and dwell times.

``meta.model`` says which learner wrote the file (one of STORED_MODELS); a file is opened
only by the same kind of learner. An older file is migrated in place inside one
transaction when it is first opened for writing: version 1 (single models before Ch.5)
gains the components, version 2 (before states had radii of their own) the states' ``r``,
NULL (every state then had its component's r_state). A process killed during the
migration leaves the old file as it was; a file that cannot be written is refused with the
reason before anything changes.

Every epoch writes the states created since the last commit, the updated links and the
epoch rows in one transaction (WAL journal, synchronous=NORMAL: durable when the process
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

SCHEMA_VERSION = 3
STORED_MODELS = ('single', 'distributed', 'appearance', 'categories', 'posmdp')
# what a model keeps beside its graph: appearance states (Ch.6) their features; the POSMDP
# (Ch.7) each state's FAB-MAP generator, its words' image positions, the frame-rate
# transition counts T and the time spent in a state under an action
MODEL_TABLES = {
    'appearance': {
        'features': 'CREATE TABLE IF NOT EXISTS features(id INTEGER PRIMARY KEY, '
                    'state INTEGER NOT NULL, category INTEGER NOT NULL, mx REAL NOT NULL, '
                    'my REAL NOT NULL, m2x REAL NOT NULL, m2y REAL NOT NULL, '
                    'n INTEGER NOT NULL, alive INTEGER NOT NULL, born INTEGER NOT NULL)',
        'state_visits': 'CREATE TABLE IF NOT EXISTS state_visits(state INTEGER PRIMARY KEY, '
                        'visits INTEGER NOT NULL)',
    },
    'posmdp': {
        # words: int32 ids; gen: float64 generator values at them (NULL: seen once)
        'posmdp_places': 'CREATE TABLE IF NOT EXISTS posmdp_places(state INTEGER PRIMARY '
                         'KEY, h INTEGER NOT NULL, frames INTEGER NOT NULL, '
                         'count INTEGER NOT NULL, words BLOB NOT NULL, gen BLOB)',
        'posmdp_positions': 'CREATE TABLE IF NOT EXISTS posmdp_positions(word INTEGER NOT '
                            'NULL, state INTEGER NOT NULL, n INTEGER NOT NULL, mx REAL NOT '
                            'NULL, my REAL NOT NULL, m2x REAL NOT NULL, m2y REAL NOT NULL, '
                            'PRIMARY KEY (word, state))',
        'posmdp_transitions': 'CREATE TABLE IF NOT EXISTS posmdp_transitions(src INTEGER '
                              'NOT NULL, action INTEGER NOT NULL, dst INTEGER NOT NULL, '
                              'n INTEGER NOT NULL, PRIMARY KEY (src, action, dst))',
        'posmdp_dwell': 'CREATE TABLE IF NOT EXISTS posmdp_dwell(src INTEGER NOT NULL, '
                        'action INTEGER NOT NULL, total REAL NOT NULL, visits INTEGER NOT '
                        'NULL, PRIMARY KEY (src, action))',
    },
}
# tables a model adds to its file when it is opened, made if missing (so files written before
# them open as they were): the POSMDP's goal evidence (smc_ros/models/goal_evidence.py),
# its examples (k in order of labelling; y 1 when the beam followed; the near-floor words as
# int32 bytes), the planner states shared by the frames it rates (a row per level made),
# the colour localiser's counts (a row per colour class: goal and seen pixel shares) and
# the colour classes they are in (one row: id 0 and e.g. 'chroma/median')
ADDED_TABLES = {
    'posmdp': {
        'posmdp_evidence': 'CREATE TABLE IF NOT EXISTS posmdp_evidence(k INTEGER PRIMARY '
                           'KEY, y INTEGER NOT NULL, words BLOB NOT NULL)',
        'posmdp_evident': 'CREATE TABLE IF NOT EXISTS posmdp_evident(level INTEGER '
                          'PRIMARY KEY, state INTEGER NOT NULL UNIQUE)',
        'posmdp_colours': 'CREATE TABLE IF NOT EXISTS posmdp_colours(colour INTEGER '
                          'PRIMARY KEY, goal REAL NOT NULL, seen REAL NOT NULL)',
        'posmdp_colour_classes': 'CREATE TABLE IF NOT EXISTS posmdp_colour_classes(id '
                                 'INTEGER PRIMARY KEY CHECK (id = 0), classes TEXT NOT '
                                 'NULL)',
    },
}
SINGLE_GRAPH = ('single', 'appearance', 'posmdp')   # one graph, component ''
_OWN_TABLES = {t for tables in (*MODEL_TABLES.values(), *ADDED_TABLES.values())
               for t in tables}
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
        self._saved = dict(conn.execute('SELECT component, COUNT(*) FROM states '
                                        'GROUP BY component'))

    # --- opening ---------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str, actions, r_state: float, model: str = 'single'):
        """Open ``path`` (creating it if missing); return (store, contents): for a
        ``single`` model the graph, for a ``distributed`` one {component: graph}.

        A new file is built under a temporary name and renamed into place only once its
        schema is committed, so a process killed while creating it leaves no half-made model
        behind (a file with no tables at all, from an interrupted creation by an older
        version, holds nothing learned and is built afresh). A directory, a missing folder
        or a file that cannot be written is refused before anything is learned."""
        actions = tuple(actions)
        if model not in STORED_MODELS:
            raise ModelFileError(f'a {model!r} model is not kept in a file (kept: '
                                 f'{list(STORED_MODELS)}); leave model_path empty')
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
            cls._create_file(path, actions, r_state, model)
        try:
            conn = sqlite3.connect(path, isolation_level=None)
            # check everything before anything could write to the file
            ok = conn.execute('PRAGMA quick_check').fetchone()[0]
            if ok != 'ok':
                raise ModelFileError(f'{path} is corrupt ({ok}); refusing to use it')
            cls._migrate(path, conn)
            graph = cls._load(path, conn, actions, model)
            conn.execute('PRAGMA journal_mode=WAL')
            conn.execute('PRAGMA synchronous=NORMAL')
            # checkpoints (the WAL copied back into the database, with an fsync) are taken
            # off the decision path by checkpoint(); this is only the backstop
            conn.execute('PRAGMA wal_autocheckpoint=20000')
            cls._touch(path, conn)
            added = ADDED_TABLES.get(model, {}).values()
            if added:
                conn.execute('BEGIN IMMEDIATE')
                for sql in added:
                    conn.execute(sql)
                conn.execute('COMMIT')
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
    def _create_file(cls, path, actions, r_state, model):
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
                cls._create(conn, actions, r_state, model)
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

    TABLES = (
        'CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL)',
        'CREATE TABLE components(name TEXT PRIMARY KEY, r_state REAL NOT NULL)',
        'CREATE TABLE states(component TEXT NOT NULL, id INTEGER NOT NULL, v INTEGER NOT NULL, '
        'x REAL, y REAL, h INTEGER NOT NULL, r REAL, PRIMARY KEY (component, id))',
        'CREATE TABLE links(component TEXT NOT NULL, src INTEGER NOT NULL, '
        'action INTEGER NOT NULL, dst INTEGER NOT NULL, n INTEGER NOT NULL, y REAL NOT NULL, '
        'PRIMARY KEY (component, src, action, dst))',
        'CREATE TABLE epochs(k INTEGER NOT NULL, component TEXT NOT NULL, t REAL NOT NULL, '
        'episode INTEGER NOT NULL, src INTEGER, action INTEGER, dst INTEGER, tau REAL, '
        'PRIMARY KEY (k, component))',
        'CREATE TABLE decisions(k INTEGER PRIMARY KEY, winner TEXT)',
    )

    @classmethod
    def _create(cls, conn, actions, r_state, model):
        conn.execute('BEGIN IMMEDIATE')
        for sql in cls.TABLES:
            conn.execute(sql)
        conn.executemany('INSERT INTO meta VALUES (?, ?)', [
            ('schema_version', str(SCHEMA_VERSION)), ('kind', KIND), ('model', model),
            ('actions', json.dumps(list(actions))), ('r_state', repr(float(r_state)))])
        if model in SINGLE_GRAPH:
            conn.execute("INSERT INTO components VALUES ('', ?)", (float(r_state),))
        for sql in MODEL_TABLES.get(model, {}).values():
            conn.execute(sql)
        conn.execute('COMMIT')

    @classmethod
    def _migrate(cls, path, conn):
        """Version 1 (one model, no components) or 2 (no state radii) to 3, in one
        transaction."""
        try:
            version = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'") \
                .fetchone()
        except sqlite3.DatabaseError:
            return                        # _load says what is wrong with the file
        if version is None or version[0] not in ('1', '2'):
            return
        try:
            conn.execute('BEGIN IMMEDIATE')
            if version[0] == '2':
                conn.execute('ALTER TABLE states ADD COLUMN r REAL')
            else:
                cls._from_v1(conn)
            conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'",
                         (str(SCHEMA_VERSION),))
            conn.execute('COMMIT')
        except sqlite3.OperationalError as exc:
            if conn.in_transaction:
                conn.execute('ROLLBACK')
            raise ModelFileError(f'{path} is a version-{version[0]} model and must be '
                                 f'migrated to version {SCHEMA_VERSION}, which failed '
                                 f'({exc}); the file is unchanged') from None

    @classmethod
    def _from_v1(cls, conn):
        """Version 1's tables as version 3's, inside the caller's transaction."""
        for old in ('states', 'links', 'epochs'):
            conn.execute(f'ALTER TABLE {old} RENAME TO {old}_v1')
        for sql in cls.TABLES[1:]:
            conn.execute(sql)
        conn.execute("INSERT INTO components SELECT '', CAST(value AS REAL) FROM meta "
                     "WHERE key = 'r_state'")
        conn.execute("INSERT INTO states SELECT '', id, v, x, y, h, NULL FROM states_v1")
        conn.execute("INSERT INTO links SELECT '', src, action, dst, n, y FROM links_v1")
        conn.execute("INSERT INTO epochs SELECT k, '', t, episode, src, action, dst, tau "
                     "FROM epochs_v1")
        for old in ('states', 'links', 'epochs'):
            conn.execute(f'DROP TABLE {old}_v1')
        conn.execute("INSERT OR REPLACE INTO meta VALUES ('model', 'single')")

    @staticmethod
    def _load(path, conn, actions, model):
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
        if meta.get('model') != model:
            raise ModelFileError(f'{path} holds a {meta.get("model")!r} model; this learner '
                                 f'is {model!r} (learner.model)')
        stored = tuple(json.loads(meta['actions']))
        if stored != actions:
            raise ModelFileError(f'{path} was learned with actions {list(stored)}, the '
                                 f'learner is configured with {list(actions)}')
        graphs = {name: ExperienceGraph(stored, float(r)) for name, r in
                  conn.execute('SELECT name, r_state FROM components ORDER BY name')}
        for comp, sid, v, x, y, h, r in conn.execute(
                'SELECT component, id, v, x, y, h, r FROM states ORDER BY component, id'):
            g = graphs.get(comp)
            if g is None or sid != g.num_states:
                raise ModelFileError(f'{path}: states of component {comp!r} are not '
                                     f'contiguous or the component is not listed')
            if r is not None and not (math.isfinite(r) and r > 0.0):
                raise ModelFileError(f'{path}: state {sid} of component {comp!r} has '
                                     f'radius {r}')
            g.add_state(Prototype(int(v), math.nan if x is None else x,
                                  math.nan if y is None else y, int(h),
                                  math.nan if r is None else float(r)))
        for comp, src, a, dst, n, y in conn.execute(
                'SELECT component, src, action, dst, n, y FROM links'):
            g = graphs.get(comp)
            if g is None or not (0 <= src < g.num_states and 0 <= dst < g.num_states
                                 and 0 <= a < len(stored) and n > 0):
                raise ModelFileError(f'{path}: invalid link ({comp!r}, {src}, {a}, {dst}, '
                                     f'n={n})')
            g.set_link(src, a, dst, n, y)
        if model in SINGLE_GRAPH:
            for table in MODEL_TABLES.get(model, {}):
                if conn.execute('SELECT COUNT(*) FROM sqlite_master WHERE name = ?',
                                (table,)).fetchone()[0] != 1:
                    raise ModelFileError(f'{path}: a {model} model without its {table} '
                                         f'table')
            if set(graphs) != {''}:
                raise ModelFileError(f'{path}: a {model} model has exactly one component')
            return graphs['']
        return graphs

    # --- writing ---------------------------------------------------------------------------

    def _new_states(self, c, name, graph):
        done = self._saved.get(name, 0)
        c.executemany('INSERT INTO states VALUES (?, ?, ?, ?, ?, ?, ?)', [
            (name, done + i, p.v, None if not p.v else p.x, None if not p.v else p.y, p.h,
             None if math.isnan(getattr(p, 'r', math.nan)) else p.r)
            for i, p in enumerate(graph.prototypes[done:])])
        return graph.num_states

    @staticmethod
    def _link(c, name, graph, link, k, t, episode, tau):
        src, act, dst = int(graph.src[link]), int(graph.act[link]), int(graph.dst[link])
        c.execute('INSERT INTO links VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(component, src, '
                  'action, dst) DO UPDATE SET n = excluded.n, y = excluded.y',
                  (name, src, act, dst, int(graph.n[link]), float(graph.y[link])))
        c.execute('INSERT INTO epochs VALUES (?, ?, ?, ?, ?, ?, ?, ?)',
                  (k, name, t, episode, src, act, dst, tau))

    def _transaction(self, write):
        c = self._conn
        c.execute('BEGIN IMMEDIATE')
        try:
            saved = write(c)
            c.execute('COMMIT')
        except BaseException:
            c.execute('ROLLBACK')
            raise
        self._saved.update(saved)

    def commit_epoch(self, graph: ExperienceGraph, link, k: int, t: float, episode: int,
                     tau: float = None):
        """The single model: write new states, link ``link`` (an index into the graph, or
        None) and epoch k (which lasted ``tau`` seconds); for appearance states and the
        POSMDP also what else changed since the last commit (``graph.store_rows()``:
        {table: rows}, written over the rows they replace)."""
        rows = graph.store_rows() if hasattr(graph, 'store_rows') else None

        def write(c):
            done = self._new_states(c, '', graph)
            if link is not None:
                self._link(c, '', graph, link, k, t, episode, tau)
            for table, table_rows in (rows or {}).items():
                if table not in _OWN_TABLES:
                    raise ValueError(f'no model table {table!r}')
                if table_rows:
                    marks = ', '.join('?' * len(table_rows[0]))
                    c.executemany(f'INSERT OR REPLACE INTO {table} VALUES ({marks})',
                                  table_rows)
            return {'': done}
        self._transaction(write)
        if rows is not None:
            graph.stored()

    def read_table(self, table: str, order: str) -> list:
        """The rows of one of a model's own tables (MODEL_TABLES), ordered by ``order``."""
        if table not in _OWN_TABLES:
            raise ValueError(f'no model table {table!r}')
        return self._conn.execute(f'SELECT * FROM {table} ORDER BY {order}').fetchall()

    def read_features(self) -> tuple:
        """(feature rows ordered by id, {state: visits}) of an appearance model."""
        rows = self.read_table('features', 'id')
        if rows and [r[0] for r in rows] != list(range(len(rows))):
            raise ModelFileError(f'{self.path}: the appearance features are not contiguous')
        return rows, dict(self.read_table('state_visits', 'state'))

    def bind(self, key: str, value: str, what: str):
        """Record ``value`` under ``key`` in a new file, or refuse a file that holds
        another (e.g. the vocabulary an appearance model's categories are words of)."""
        row = self._conn.execute('SELECT value FROM meta WHERE key = ?', (key,)).fetchone()
        if row is None:
            self._conn.execute('INSERT INTO meta VALUES (?, ?)', (key, value))
        elif row[0] != value:
            raise ModelFileError(f'{self.path} was learned with another {what} '
                                 f'({row[0]}, this one is {value}); its states mean nothing '
                                 f'under this one')

    def add_component(self, name: str, graph: ExperienceGraph):
        """The distributed model: a new component, with whatever its graph already holds
        (a bootstrapped copy)."""
        def write(c):
            c.execute('INSERT INTO components VALUES (?, ?)', (name, graph.r_state))
            done = self._new_states(c, name, graph)
            src, act, dst, n, y = graph.links()
            c.executemany('INSERT INTO links VALUES (?, ?, ?, ?, ?, ?)',
                          [(name, *r) for r in zip(src.tolist(), act.tolist(), dst.tolist(),
                                                   n.tolist(), y.tolist())])
            return {name: done}
        self._transaction(write)

    def commit_epochs(self, agent, links: dict, k: int, t: float, episode: int, tau):
        """The distributed model: every component's new states, its link at epoch k
        (``links``: component -> link index) and the component that steered."""
        def write(c):
            saved = {}
            for name, comp in agent.components.items():
                saved[name] = self._new_states(c, name, comp.graph)
                if name in links:
                    self._link(c, name, comp.graph, links[name], k, t, episode, tau)
            c.execute('INSERT OR REPLACE INTO decisions VALUES (?, ?)', (k, agent.winner))
            return saved
        self._transaction(write)

    def checkpoint(self):
        """Copy the write-ahead log into the database file (call between decisions: at the
        end of an episode, or from a timer). Committed epochs are durable without it."""
        self._conn.execute('PRAGMA wal_checkpoint(PASSIVE)')

    def num_epochs(self) -> int:
        return self._conn.execute('SELECT MAX(COALESCE((SELECT MAX(k) FROM epochs), 0), '
                                  'COALESCE((SELECT MAX(k) FROM decisions), 0))').fetchone()[0]

    def close(self):
        self._conn.close()


def read_links(path: str, component: str = '') -> dict:
    """{(src, action, dst): (n, y)} of one component of a model file ('' = the single
    model; for tests and tools). Opening replays a WAL left by a killed writer, as any
    reader would; nothing else is written."""
    if not os.path.exists(path):
        raise ModelFileError(f'no model file at {path}')
    conn = sqlite3.connect(path)
    try:
        return {(s, a, d): (n, y) for s, a, d, n, y in
                conn.execute('SELECT src, action, dst, n, y FROM links WHERE component = ?',
                             (component,))}
    finally:
        conn.close()
