"""Plots of the Ch.4 studies, in the manner of the thesis's Figures 4.9-4.19: learning curves
from the :class:`~smc_ros.studies.protocol.RunRecord` rows and the learned graphs."""

import math
import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from .blocks import by_block  # noqa: E402

COLOURS = {'smdp': 'tab:blue', 'qlearning': 'tab:orange', 'random': 'tab:gray',
           'qlambda': 'tab:green', 'dqn': 'tab:red', 'dqn_image': 'tab:purple',
           'smdp_fresh': 'tab:orange', 'smdp_reused': 'tab:blue',
           'distributed': 'tab:blue', 'combinatorial': 'tab:red',
           'bootstrapped': 'tab:blue', 'fresh': 'tab:orange', 'categories': 'tab:green'}


def _colours(policies) -> dict:
    """{policy: colour}: the fixed colour of a known policy, and for any other (a sweep's
    setting, say) a tab10 colour no policy in the same figure has."""
    out = {p: COLOURS[p] for p in policies if p in COLOURS}
    free = [c for c in (f'tab:{n}' for n in ('blue', 'orange', 'green', 'red', 'purple',
                                             'brown', 'pink', 'gray', 'olive', 'cyan'))
            if c not in out.values()]
    for i, p in enumerate(q for q in policies if q not in out):
        out[p] = free[i % len(free)] if free else None
    return out


def _by_run(rows, policy, key, runs):
    return [[getattr(r, key) for r in rows if r.policy == policy and r.run == k]
            for k in range(1, runs + 1)]


def _block_curve(ax, rows, colour, label, k=5):
    """One policy's fraction of runs reaching the goal per block of ``k`` runs, drawn at
    the block's middle run with its 95% seed-bootstrap interval (``by_block``)."""
    blocks = by_block(rows, k)
    mid = [(b['runs'][0] + b['runs'][1]) / 2.0 for b in blocks]
    frac = [b['reached'] / b['of'] for b in blocks]
    lo, hi = zip(*(b['reached_ci95_over_seeds'] for b in blocks))
    ax.plot(mid, frac, '-o', ms=4, lw=2, color=colour, label=f'{label}, runs in blocks of {k}')
    ax.fill_between(mid, lo, hi, color=colour, alpha=0.15)


def plot_study(study_name, rows, snapshots, out_dir, study):
    policies = list(dict.fromkeys(r.policy for r in rows))
    colours = _colours(policies)
    key = 'time_in_view_s' if study_name == 'ch4-study3' else 'time_to_goal_s'
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for p in policies:
        # a policy may have fewer runs than another (the deep baseline's 200 beside 20)
        n = max(r.run for r in rows if r.policy == p)
        x = np.arange(1, n + 1)
        vals = _by_run(rows, p, key, n)
        med = [np.median(v) for v in vals]
        lo = [np.percentile(v, 25) for v in vals]
        hi = [np.percentile(v, 75) for v in vals]
        c = colours[p]
        ms = 3 if n <= 50 else 0
        axes[0].plot(x, med, '-o', ms=ms, color=c, label=p)
        axes[0].fill_between(x, lo, hi, color=c, alpha=0.15)
        if study_name == 'ch4-study3':
            coll = [np.mean(v) for v in _by_run(rows, p, 'collisions', n)]
            axes[1].plot(x, coll, '-o', ms=ms, color=c, label=p)
        elif n >= 10:          # per run faint; per block of 5 bold, with its seed interval
            axes[1].plot(x, [np.mean(v) for v in _by_run(rows, p, 'reached', n)], '-',
                         color=c, alpha=0.3, lw=0.8)
            _block_curve(axes[1], [r for r in rows if r.policy == p], c, p)
        else:
            axes[1].plot(x, [np.mean(v) for v in _by_run(rows, p, 'reached', n)], '-o',
                         ms=ms, color=c, label=p)
        if not any(r.states for r in rows if r.policy == p):
            continue                     # no model to size (the deep baseline)
        axes[2].plot(x, [np.median(v) for v in _by_run(rows, p, 'states', n)], '-', color=c,
                     label=f'{p} states')
        axes[2].plot(x, [np.median(v) for v in _by_run(rows, p, 'links', n)], '--',
                     color=c, label=f'{p} links')
    seeds = len({r.seed for r in rows})
    axes[0].set_ylabel('time marker in view (s)' if study_name == 'ch4-study3'
                       else 'time to goal (s)')
    axes[0].set_title(f'{study_name}: median and IQR over {seeds} seed'
                      f'{"" if seeds == 1 else "s"}')
    axes[1].set_ylabel('collisions per run (mean)' if study_name == 'ch4-study3'
                       else 'fraction of runs reaching the goal')
    axes[1].set_title('collisions with the marker' if study_name == 'ch4-study3'
                      else 'runs to goal (band: 95% over seeds)')
    axes[2].set_ylabel('count (median over seeds)')
    axes[2].set_title('model size after each run')
    for ax in axes:
        ax.set_xlabel('run')
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'learning_curves.png'), dpi=100)
    plt.close(fig)
    if study_name == 'ch4-study1':
        efficiency_figure(rows, os.path.join(out_dir, 'sample_efficiency.png'))
    if any(r.bearing_scored for r in rows):
        bearing_figure(rows, os.path.join(out_dir, 'bearing.png'), study_name, colours)
    if any(math.isfinite(r.marker_state_auc) for r in rows):
        marker_state_figure(rows, os.path.join(out_dir, 'marker_states.png'), study_name,
                            colours)
    for name, snap in snapshots.items():
        title = f'{study_name} seed 0: {name.replace("_run", " after run ")}'
        if 'components' in snap:                 # the distributed model: one per component
            for comp, csnap in sorted(snap['components'].items()):
                graph_figure(csnap, os.path.join(out_dir, f'graph_{name}_{comp}.png'),
                             f'{title}, component {comp} (A = {csnap["affordance"]:.2f})',
                             what=comp)
        else:
            graph_figure(snap, os.path.join(out_dir, f'graph_{name}.png'), title)


def bearing_figure(rows, path, study_name, colours):
    """Per policy and run, the mean over seeds of ``bearing_state`` (solid: the marker's
    bearing told by the state's earlier runs) and ``bearing_base`` (dashed: by the earlier
    runs' commonest bearing alone); docs/studies.md, "What a study writes"."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for p in dict.fromkeys(r.policy for r in rows):
        scored = [r for r in rows if r.policy == p and r.bearing_scored]
        if not scored:
            continue
        runs = sorted({r.run for r in scored})
        for key, style, what in (('bearing_state', '-o', 'state'),
                                 ('bearing_base', '--', 'base rate')):
            ax.plot(runs, [np.mean([getattr(r, key) for r in scored if r.run == k])
                           for k in runs], style, ms=3, color=colours.get(p),
                    label=f'{p}: {what}')
    _save_per_run(fig, ax, path, 'share of marker-in-view frames',
                  f"{study_name}: the marker's bearing told from earlier runs (mean over "
                  f'seeds)')


def marker_state_figure(rows, path, study_name, colours):
    """Per policy and run, the mean over seeds of ``marker_state_auc``: how well what the
    earlier runs saw in each state tells the frames with the marker in front (0.5, dashed:
    the states carry nothing of it from run to run); docs/studies.md, "What a study
    writes"."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for p in dict.fromkeys(r.policy for r in rows):
        scored = [r for r in rows if r.policy == p and math.isfinite(r.marker_state_auc)]
        if not scored:
            continue
        runs = sorted({r.run for r in scored})
        ax.plot(runs, [np.mean([r.marker_state_auc for r in scored if r.run == k])
                       for k in runs], '-o', ms=3, color=colours.get(p), label=p)
    ax.axhline(0.5, color='grey', ls='--', lw=1, label='chance')
    _save_per_run(fig, ax, path, 'AUC: marker in front, from earlier runs',
                  f'{study_name}: what the states carry of the marker from run to run '
                  f'(mean over seeds)')


def _save_per_run(fig, ax, path, ylabel, title):
    """What the per-run figures share: runs along x, a 0-1 scale, the legend, the file."""
    ax.set_xlabel('run')
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.02)
    ax.set_title(title, fontsize=10)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def efficiency_figure(rows, path, reference='smdp', window=5):
    """Every learner's rolling median time to the goal (``window`` runs pooled over seeds)
    against the simulated robot minutes it had spent, per seed, by then: one time axis for
    all, the reference's median over runs 16-20 as a line."""
    from .efficiency import rolling_medians, sample_efficiency
    eff = sample_efficiency(rows, reference, window)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    policies = list(dict.fromkeys(r.policy for r in rows))
    colours = _colours(policies)
    for p in policies:
        curve = rolling_medians(rows, p, window)
        if curve:
            k = len({r.seed for r in rows if r.policy == p})
            ax.plot([m for _, _, m in curve], [med for _, med, _ in curve], '-',
                    color=colours[p], label=f'{p} ({k} seed{"" if k == 1 else "s"})')
    if eff:
        ax.axhline(eff['target_median_s'], color='k', ls=':', lw=1,
                   label=f'{reference} runs 16-20 median')
    ax.set_xscale('symlog', linthresh=10)
    ax.set_xlabel('simulated robot minutes per seed (cumulative)')
    ax.set_ylabel(f'time to goal (s), rolling median of {window} runs')
    ax.set_title('sample efficiency: time to the goal against robot time spent')
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:                                 # fewer runs than the window: nothing to draw
        ax.text(0.5, 0.5, f'fewer than {window} runs', ha='center', transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def affordance_figure(components, path, study_name):
    """A_k and P(goal within 30 s) of every component, per seed, labelled by what it is in
    the arena (Figs. 5.14-5.16)."""
    rows = [c for c in components if c['object']]
    objects = sorted({c['object'] for c in rows}, key=lambda o: (o != 'marker', o))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, label in ((axes[0], 'affordance', 'affordance A_k (goal predictability)'),
                           (axes[1], 'reach_probability_30s', 'P(goal within 30 s)')):
        data = [[c[key] for c in rows if c['object'] == o] for o in objects]
        ax.boxplot(data, showfliers=False)
        for i, d in enumerate(data, 1):
            ax.scatter(np.full(len(d), i) + np.linspace(-0.1, 0.1, len(d)), d, s=10,
                       color='tab:red' if objects[i - 1] == 'marker' else 'tab:gray', zorder=3)
        ax.set_xticks(range(1, len(objects) + 1), objects, rotation=20, fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    seeds = len({c['seed'] for c in rows})
    axes[0].set_title(f'{study_name}: each component after the last run, {seeds} seed'
                      f'{"" if seeds == 1 else "s"}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def graph_figure(snap, path, title, what='marker'):
    """States at their prototype image position (beam-broken states ringed; unseen-marker
    states in a column at the left), links as lines, coloured by value."""
    v, x, y, h = (np.asarray(snap[k]) for k in ('v', 'x', 'y', 'h'))
    value = np.asarray(snap['value'])
    px, py = x.astype(float).copy(), y.astype(float).copy()
    hidden = v == 0
    px[hidden] = -0.15
    py[hidden] = np.where(h[hidden] == 1, 0.9, 0.5)
    fig, ax = plt.subplots(figsize=(6.2, 5))
    for s, d in zip(snap['src'], snap['dst']):
        if s != d:
            ax.plot([px[s], px[d]], [py[s], py[d]], color='0.7', lw=0.4, zorder=1)
    sc = ax.scatter(px, py, c=value, cmap='viridis', s=18, zorder=2)
    ax.scatter(px[h == 1], py[h == 1], facecolors='none', edgecolors='red', s=60,
               label='beam broken', zorder=3)
    ax.axvline(-0.05, color='0.5', lw=0.5)
    ax.text(-0.15, 0.05, f'{what}\nnot seen', ha='center', fontsize=7)
    ax.set_xlim(-0.25, 1.02)
    ax.set_ylim(1.02, -0.02)
    ax.set_xlabel(f'{what} x in image (prototype)')
    ax.set_ylabel(f'{what} y in image (prototype)')
    n_links = len(snap['src'])
    ax.set_title(f'{title}\n{len(v)} states, {n_links} links', fontsize=9)
    fig.colorbar(sc, ax=ax, label='V(s)')
    ax.legend(fontsize=7, loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)



def traversal_figure(snap, path, title):
    """How often each link was traversed (its n) and links by transition probability
    n / N(s, a) (Figs. 6.9-6.10): many links seen once mean a fragmented state space."""
    src, act, n = (np.asarray(snap[k]) for k in ('src', 'act', 'n'))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    if len(n):
        key = src * 16 + act
        total = np.bincount(np.unique(key, return_inverse=True)[1], weights=n)
        prob = n / total[np.unique(key, return_inverse=True)[1]]
        axes[0].hist(n, bins=np.arange(1, max(int(n.max()), 2) + 2) - 0.5, color='tab:blue')
        axes[1].hist(prob, bins=np.linspace(0, 1, 21), color='tab:green')
        once = 100.0 * float(np.mean(n == 1))
        axes[0].set_title(f'{len(n)} links: mean n {n.mean():.1f}, median '
                          f'{np.median(n):.0f}, {once:.0f}% once', fontsize=9)
    axes[0].set_xlabel('traversals n of a link')
    axes[0].set_ylabel('links')
    axes[0].set_yscale('log')
    axes[1].set_xlabel('transition probability n / N(s, a)')
    axes[1].set_ylabel('links')
    fig.suptitle(title, fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
