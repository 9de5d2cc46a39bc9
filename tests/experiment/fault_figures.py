"""The figures of the README's "Safety and faults" table, measured on the closed-loop runs
of ``test_robustness.py`` (the same scenarios, imported from it), printed as a markdown
list. Not a test (no ``test_`` prefix): run ``python tests/experiment/fault_figures.py`` (about a
minute of CPU: four runs, the longest ~70 s of simulated time).

Definitions, per row, within the row's window:

* window: from the fault's or disturbance's start to 1 s after its end (a board move that
  goes back: after the way back), cut short at the start of the next event of the same
  run (the teaching faults are 0.6 s apart) and at the end of the run; a row's own extra
  window (e.g. "back to ~5 N") is the one its test uses;
* peak wrench: the largest ``|log["wrench_commanded"][:, :3]|`` (the commanded impedance
  force, TCP frame, any axis; "(clip)" when it is at ``h_max``);
* min tank: ``min(log["tank_energy"])``;
* contact: the largest ``np.linalg.norm(log["contact_wrench"][:, :3], axis=1)`` (the
  ground-truth contact force), on the rows that mention contact;
* gives way: the largest ``tcp_pose_world`` displacement along the push (world +y) from
  the push's start; pushed off its path: the largest distance of the TCP from the hand's
  target (``hand_target``) minus the largest in the 0.5 s before the fault;
* speed / hand force: the largest ``|twist[:, :3]|`` / ``|operator_wrench[:, :3]|``.

The unclipped impedance wrench (the "56 N before the clip" of an earlier measurement) is
not logged, so it is not re-measured here.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import test_robustness as tr  # noqa: E402

POST = 1.0  # s after the end of a fault or disturbance


# ------------------------------------------------------------------ the runs


def run_all() -> dict:
    """The four closed-loop runs (plain data: logs, times, limits)."""
    runs = {}
    s, log = tr.fault_run.__wrapped__()
    runs["teach"] = {"log": log, "h_max": float(s.controller.tank.h_max[0])}
    s, tl, log = tr.abuse_run.__wrapped__()
    runs["abuse"] = {"log": log, "h_max": float(s.controller.tank.h_max[0]),
                     "release": tl.releases[0], "path_start": tl.segments[0].path_start_time,
                     "push": (s.pushes[0].start, s.pushes[0].duration)}
    with pytest.MonkeyPatch.context() as mp:
        s, result, calls = tr._forced_qp_failure_run(mp)
    assert result.complete, result.reason
    runs["qp"] = {"log": result.log, "h_max": float(s.controller.tank.h_max[0]),
                  "failed": calls["failed"]}
    s, tl, log = tr.board_run.__wrapped__()
    runs["board"] = {"log": log, "h_max": float(s.controller.tank.h_max[0]),
                     "release": tl.releases[0]}
    return runs


# ------------------------------------------------------------------ the figures


def _col(log, key):
    return np.asarray(log[key])


def _mask(log, a, b):
    t = log["t"]
    return (t >= a - 1e-9) & (t < b - 1e-9) if b < t[-1] else t >= a - 1e-9


def _window(log, start, end, next_start=None):
    """[start, min(end + POST, next_start, end of run)) and whether it was cut short."""
    b = end + POST
    cut = next_start is not None and next_start < b
    if cut:
        b = next_start
    return start, min(b, float(log["t"][-1]) + 1e-6), cut


def _wrench(n, h_max):
    s = f"{n:.2f} N" if n < 1.0 else f"{n:.1f} N"
    return s + (" (clip)" if n >= h_max - 1e-9 else "")


def figures(run, a, b):
    log = run["log"]
    m = _mask(log, a, b)
    peak = float(np.abs(_col(log, "wrench_commanded")[m, :3]).max())
    tank = float(_col(log, "tank_energy")[m].min())
    contact = float(tr._force(log)[m].max())
    return {"peak": peak, "tank": tank, "contact": contact,
            "text": f"{_wrench(peak, run['h_max'])} / {tank:.2f} J"}


def gives_way_y(run, a, b):
    log = run["log"]
    m = _mask(log, a, b)
    y = _col(log, "tcp_pose_world")[:, 1]
    i0 = int(np.flatnonzero(m)[0])
    return float((y[m] - y[i0]).max())


def _span(a, b, rel=0.0):
    r = "rel + " if rel else ""
    return f"{r}{a - rel:.2f}-{b - rel:.2f} s"


def report(runs) -> str:
    out = []
    teach, abuse, qp, board = runs["teach"], runs["abuse"], runs["qp"], runs["board"]
    lt = teach["log"]
    rel = board["release"]

    # teaching faults (fault_run: FAULTS then LONG_BIAS) and the same kinds running alone
    # on the board (board_run: AUTO_FAULTS, s after the release)
    starts = [f[1] for f in tr.FAULTS + [tr.LONG_BIAS]]
    by_kind = {f[0]: f for f in tr.FAULTS}
    auto = {f[0]: f for f in tr.AUTO_FAULTS}
    auto_starts = [rel + f[1] for f in tr.AUTO_FAULTS] + [rel + tr.RAISE]

    def teach_fig(kinds):
        first, last = by_kind[kinds[0]], by_kind[kinds[-1]]
        a, end = first[1], last[1] + last[2]
        nxt = min((s for s in starts if s > last[1]), default=None)
        a, b, cut = _window(lt, a, end, nxt)
        f = figures(teach, a, b)
        note = f"{_span(a, b)}"
        if cut:
            full = figures(teach, a, min(end + POST, float(lt["t"][-1]) + 1e-6))
            note += f", cut at the next fault; the uncut 1 s window: {full['text']}"
        return f, note

    def auto_fig(kind):
        _, t0, d, _, _ = auto[kind]
        a, end = rel + t0, rel + t0 + d
        nxt = min(s for s in auto_starts if s > a)
        a, b, cut = _window(board["log"], a, end, nxt)
        f = figures(board, a, b)
        note = _span(a, b, rel)
        if cut:
            full = figures(board, a, end + POST)
            note += f", cut at the next fault; the uncut 1 s window: {full['text']}"
        return f, note

    rows = [("NaN / inf F/T sample", ["nan", "inf"], "nan", True, "teaching ",
             "running alone on the board "),
            ("stuck reading", ["stuck"], "stuck", True, "", "running alone "),
            ("saturated reading", ["saturated"], "saturated", False, "", "running alone "),
            ("bias step", ["bias_step"], "bias_step", False, "", "running alone "),
            ("dropped samples (50 %)", ["dropped"], "dropped", True, "", "running alone ")]
    lines = {}
    for name, kinds, akind, contact, tlab, alab in rows:
        ft, nt = teach_fig(kinds)
        fa, na = auto_fig(akind)
        text = f"{tlab}{ft['text']}; {alab}{fa['text']}"
        if contact:
            text += f", contact {fa['contact']:.1f} N"
        lines[name] = (text, [f"teaching {nt}", f"running alone {na} (rel = release "
                                                 f"{rel:.2f} s)"])

    # the long bias step (teaching: fault_run is the only run with one)
    _, t0, d, *_ = tr.LONG_BIAS
    a, b, _ = _window(lt, t0, t0 + d)
    f = figures(teach, a, b)
    tcp = _col(lt, "tcp_pose_world")[:, :3]
    dev = np.linalg.norm(tcp - _col(lt, "hand_target")[:, :3], axis=1)
    before = dev[_mask(lt, t0 - 0.5, t0)].max()
    off = dev[_mask(lt, a, b)].max() - before
    g = _col(lt, "autonomy")
    lines["bias step longer than the hold"] = (
        f"teaching: {f['text']}, pushed {100 * off:.0f} cm off the hand's path, "
        f"γ ≤ {g[_mask(lt, a, b)].max():.2f}",
        [f"teaching {_span(a, b)} (to the end of the run); TCP-to-hand-target distance "
         f"{100 * before:.1f} cm before -> {100 * (before + off):.1f} cm"])

    # yank, then the shove on the released robot (abuse_run)
    la = abuse["log"]
    shove0 = abuse["release"] + abuse["push"][0]
    a, b, cut = _window(la, abuse["path_start"], abuse["release"], shove0)
    f = figures(abuse, a, b)
    m = _mask(la, a, b)
    v = np.linalg.norm(_col(la, "twist")[m, :3], axis=1).max()
    hand = np.linalg.norm(_col(la, "operator_wrench")[m, :3], axis=1).max()
    lines["yank"] = (f"{f['text']}",
                     [f"{_span(a, b)} (the hand's path to the release + 1 s, cut at the "
                      f"shove); TCP up to {v:.2f} m/s, hand force up to {hand:.1f} N"])
    a, b, _ = _window(la, shove0, shove0 + abuse["push"][1])
    f = figures(abuse, a, b)
    lines["100 N shove, robot in teaching mode"] = (
        f"gives way {100 * gives_way_y(abuse, a, b):.0f} cm; {f['text']}",
        [f"{_span(a, b)}; γ ≤ {_col(la, 'autonomy')[_mask(la, a, b)].max():.2f}"])

    # the shove while running alone, the board's moves (board_run)
    lb = board["log"]
    g = _col(lb, "autonomy")
    f_c = tr._force(lb)
    a, b, _ = _window(lb, rel + tr.SHOVE, rel + tr.SHOVE + 0.5)
    f = figures(board, a, b)
    i0 = np.searchsorted(lb["t"], a)
    lines["100 N shove while running alone"] = (
        f"γ {g[i0 - 1]:.2f} → {g[_mask(lb, a, b)].min():.2f}, gives way "
        f"{100 * gives_way_y(board, a, b):.0f} cm; {f['text']}",
        [_span(a, b, rel)])

    def recovered(t_after):  # the test's window: median contact over 1 s
        return float(np.median(f_c[_mask(lb, rel + t_after, rel + t_after + 1.0)]))

    a, b, _ = _window(lb, rel + tr.RAISE, rel + tr.RAISE + 0.2 + 2.0 + 0.2, rel + tr.PULL)
    f = figures(board, a, b)
    lines["board raised 2 cm in 0.2 s"] = (
        f"contact peak {f['contact']:.1f} N, γ ≥ {g[_mask(lb, a, b)].min():.2f}, back to "
        f"{recovered(tr.RAISE + 3.5):.1f} N; {f['text']}",
        [_span(a, b, rel) + f"; back to: median contact rel + {tr.RAISE + 3.5:.1f}-"
         f"{tr.RAISE + 4.5:.1f} s"])
    a, b, _ = _window(lb, rel + tr.PULL, rel + tr.PULL_BACK + 2.0, rel + tr.SIDE)
    f = figures(board, a, b)
    lost = f_c[_mask(lb, rel + tr.PULL + 0.2, rel + tr.PULL_BACK)].max()
    lines["board pulled away 6 cm"] = (
        f"contact ≤ {lost:.2f} N while away, peak {f['contact']:.1f} N, back to "
        f"{recovered(tr.PULL_BACK + 3.5):.1f} N; {f['text']}",
        [_span(a, b, rel) + f"; away: rel + {tr.PULL + 0.2:.1f}-{tr.PULL_BACK:.1f} s; back "
         f"to: median contact rel + {tr.PULL_BACK + 3.5:.1f}-{tr.PULL_BACK + 4.5:.1f} s"])
    a, b, _ = _window(lb, rel + tr.SIDE, rel + tr.SIDE + 0.1 + 2.0 + 0.1, rel + tr.SHOVE)
    f = figures(board, a, b)
    lines["board pushed 8 cm sideways in 0.1 s"] = (
        f"contact ≤ {f['contact']:.1f} N, back to {recovered(tr.SIDE + 5.0):.1f} N; "
        f"{f['text']}",
        [_span(a, b, rel) + f"; back to: median contact rel + {tr.SIDE + 5.0:.1f}-"
         f"{tr.SIDE + 6.0:.1f} s"])

    # the forced QP failure
    lq = qp["log"]
    rows_failing = np.flatnonzero(np.diff(_col(lq, "qp_failures")) > 0) + 1
    t_fail = lq["t"][rows_failing]
    a, b, _ = _window(lq, t_fail[0], t_fail[-1])
    f = figures(qp, a, b)
    K = _col(lq, "stiffness")
    rises = int(np.count_nonzero(np.any(K[rows_failing] > K[rows_failing - 1] + 1e-12,
                                        axis=1)))
    lines["stiffness QP forced to fail"] = (
        f"{f['text']}",
        [f"{_span(a, b)} (failing {t_fail[0]:.3f}-{t_fail[-1]:.3f} s); "
         f"{qp['failed']} failed, qp_failures = {int(_col(lq, 'qp_failures')[-1])}, "
         f"stiffness rose on {rises} of them"])

    out.append("Figures of README \"Safety and faults\" (peak wrench / min tank):\n")
    for name, (text, notes) in lines.items():
        out.append(f"- **{name}**: {text}")
        for n in notes:
            out.append(f"  - {n}")
    return "\n".join(out)


def main():
    print(report(run_all()))


if __name__ == "__main__":
    main()
