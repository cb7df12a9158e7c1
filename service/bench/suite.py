"""``safehrc bench all`` / ``make bench``: every benchmark, then the generated results tables.

Each benchmark runs as its own ``safehrc bench NAME --json DIR/NAME.json`` process (a crash or
a fault in one does not take the others down; its log is DIR/NAME.log). ``safehrc bench table``
renders the table again from the JSON files already in DIR, without running anything.

README.md's block (between ``<!-- bench-all:begin -->`` and ``<!-- bench-all:end -->``) holds
the headline figures next to the dissertation's and the baselines' (each from the JSON of this
run, never typed in); docs/results.md's block (``<!-- bench-all:begin results -->`` …) holds the
same, then every goal of every benchmark with its measured value and met / not met, then how
long each benchmark took.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safehrc.bench.common import BenchError
from safehrc.errors import ConfigError

BEGIN = "<!-- bench-all:begin -->"
END = "<!-- bench-all:end -->"
RESULTS = "results"
"""Name of docs/results.md's block: ``<!-- bench-all:begin results -->`` … ``end results``."""

# (name, extra arguments) in the order they run; the realtime ones last, on a machine that has
# calmed down from the lockstep ones.
BENCHES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("observer", ()),
    ("control", ()),
    ("cdi", ()),
    ("loop", ("--seconds", "60")),
    ("telemetry", ("--seconds", "60")),
    ("soak", ()),  # --minutes from bench all's own option
)
NAMES = tuple(name for name, _ in BENCHES)


@dataclass(frozen=True)
class Row:
    """One headline: what, the dissertation's figure, the baseline's, ours (text)."""

    area: str
    what: str
    dissertation: str
    baseline: str
    ours: str


# ------------------------------------------------------------------------------- running
def run_all(
    out_dir: Path,
    *,
    config: str | None,
    soak_minutes: float,
    only: Sequence[str] | None = None,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """Run the benchmarks (``only``: a subset, by name) one process each; return the run log
    (also written to DIR/all.json). A benchmark that fails is recorded and the others run."""
    unknown = sorted(set(only or ()) - set(NAMES))
    if unknown:
        raise ConfigError("--only", "", "benchmark names among " + ", ".join(NAMES), unknown)
    out_dir.mkdir(parents=True, exist_ok=True)
    record_file = out_dir / "all.json"
    record: dict[str, Any] = (
        json.loads(record_file.read_text(encoding="utf-8")) if record_file.exists() else {}
    )
    record.setdefault("runs", {})
    for name, extra in BENCHES:
        if only and name not in only:
            continue
        args = list(extra)
        if name == "soak":
            args = ["--minutes", f"{soak_minutes:g}"]
        cmd = [sys.executable, "-m", "safehrc.cli", "bench", name, *args]
        figures_file = out_dir / f"{name}.json"
        figures_file.unlink(missing_ok=True)  # a failed run must not leave an old one behind
        cmd += ["--json", str(figures_file)]
        if config:
            cmd += ["--config", config]
        log(f"bench all: {name} ({' '.join(cmd[3:])}), log in {out_dir / (name + '.log')}")
        t0 = time.monotonic()
        with (out_dir / f"{name}.log").open("w", encoding="utf-8") as out:
            proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, check=False)
        wall = round(time.monotonic() - t0, 1)
        record["runs"][name] = {
            "command": "safehrc " + " ".join(cmd[3:]),
            "exit_code": proc.returncode,
            "wall_s": wall,
            "finished": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        }
        log(f"bench all: {name} exit {proc.returncode} after {wall:g} s")
        record_file.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return record


def load_figures(out_dir: Path) -> dict[str, dict[str, Any]]:
    """NAME → the figures in DIR/NAME.json, for the benchmarks that left one."""
    figures = {}
    for name in NAMES:
        path = out_dir / f"{name}.json"
        if path.exists():
            try:
                figures[name] = json.loads(path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as exc:
                raise ConfigError(str(path), "", "a benchmark's JSON", str(exc)) from exc
    return figures


# ------------------------------------------------------------------------------ rendering
def fmt(value: Any, digits: int = 3) -> str:
    """A measured value as short text: floats to ``digits`` significant digits, lists as
    a / b / c, dicts as k: v; None as —."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value == 0.0:
            return "0"
        magnitude = math.floor(math.log10(abs(value)))
        if -3 <= magnitude < 6:
            return f"{round(value, max(0, digits - 1 - magnitude)):g}"
        return f"{value:.{digits - 1}e}"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return " / ".join(fmt(v, digits) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k}: {fmt(v, digits)}" for k, v in value.items())
    return str(value)


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100.0 * x:.1f} %"


def _get(d: Any, *keys: Any) -> Any:
    """d[k1][k2]… or None where any level is missing (an older JSON, a failed benchmark)."""
    for k in keys:
        try:
            d = d[k]
        except (KeyError, IndexError, TypeError):
            return None
    return d


def _observer_rows(f: dict[str, Any]) -> list[Row]:
    def scenario(name: str) -> dict[str, Any] | None:
        return next((s for s in f.get("scenarios", []) if s["scenario"] == name), None)

    def variant(res: dict[str, Any] | None, prefix: str) -> dict[str, Any] | None:
        if res is None:
            return None
        return next((o for o in res["observers"] if o["variant"].startswith(prefix)), None)

    sine = scenario("observer-sec34-sine")
    square = scenario("observer-sec35-square")
    ismo_sine, mo_sine = variant(sine, "ismo"), variant(sine, "momentum, q̇ filtered")
    ismo_sq, mo_sq = variant(square, "ismo"), variant(square, "momentum, q̇ filtered")
    conv = _get(f, "convergence", "zero", "converged_s")
    cpu = _get(f, "compute_us", "ismo", "cpu")
    mo_cpu = _get(f, "compute_us", "momentum", "cpu")
    return [
        Row(
            "observer",
            "τ̂ RMSE, Sec. 3.4 sinusoid, % of peak (j1 / j2 / j3)",
            "plots only (Fig. 3.2)",
            f"momentum K_O {fmt(_get(mo_sine, 'k_o'))}: {fmt(_get(mo_sine, 'tau_rmse_pct'), 2)}",
            fmt(_get(ismo_sine, "tau_rmse_pct"), 2),
        ),
        Row(
            "observer",
            "q̂̇ RMSE, Sec. 3.4 sinusoid [rad/s]",
            "—",
            f"filtered difference: {fmt(_get(mo_sine, 'dq_rmse_rad_s'), 2)}",
            fmt(_get(ismo_sine, "dq_rmse_rad_s"), 2),
        ),
        Row(
            "observer",
            "50 % step delay, Sec. 3.5 squares [ms]",
            "—",
            f"momentum K_O {fmt(_get(mo_sq, 'k_o'))}: {fmt(_get(mo_sq, 'step_delay_ms'))}",
            fmt(_get(ismo_sq, "step_delay_ms")),
        ),
        Row(
            "observer",
            "convergence from x̂(0) = 0, Sec. 3.4 [s]",
            "≈ 0.0625",
            "—",
            fmt(conv),
        ),
        Row(
            "observer",
            "compute per step, 3 joints, CPU p50 / p99 [µs]",
            "—",
            f"momentum: {fmt([_get(mo_cpu, 'p50'), _get(mo_cpu, 'p99')], 2)}",
            fmt([_get(cpu, "p50"), _get(cpu, "p99")], 2),
        ),
    ]


def _cdi_rows(f: dict[str, Any]) -> list[Row]:
    held = _get(f, "cdi", "held_out") or {}
    base = _get(f, "baseline", "held_out") or {}
    equal = _get(f, "baseline_equal_alarms", "held_out")

    def alarms(who: str) -> float | None:
        sets = [_get(f, who, "held_out"), _get(f, who, "free_motion")]
        minutes = sum(s["free_minutes"] for s in sets if s)
        alarms = sum(s["false_alarms"] for s in sets if s)
        return 10.0 * alarms / minutes if minutes else None

    offline = _get(f, "model_offline", "test_accuracy")
    at_equal = (
        ""
        if equal is None
        else (
            f"; tuned within the CDI's false-alarm rate: {_pct(equal.get('event_accuracy'))}"
            f" ({fmt(alarms('baseline_equal_alarms'))} alarms / 10 min)"
        )
    )
    return [
        Row(
            "CDI",
            "offline test accuracy at b = 300 ms (the shipped model)",
            "96.5 %",
            "—",
            _pct(offline),
        ),
        Row(
            "CDI",
            f"held-out events identified before they end ({fmt(held.get('events'))} events)",
            "99.6 % (465 / 467)",
            f"thresholds on the momentum residual: {_pct(base.get('event_accuracy'))}" + at_equal,
            _pct(held.get("event_accuracy")),
        ),
        Row(
            "CDI",
            "detection delay median / p95 [ms]",
            "≈ 20",
            fmt([base.get("delay_ms_median"), base.get("delay_ms_p95")]),
            fmt([held.get("delay_ms_median"), held.get("delay_ms_p95")]),
        ),
        Row(
            "CDI",
            "false alarms per 10 min of free motion",
            "—",
            fmt(alarms("baseline")),
            fmt(alarms("cdi")),
        ),
        Row(
            "CDI",
            "compute per cycle (features + forward + diagnoser), p50 / p99 [µs]",
            "—",
            "—",
            fmt([_get(f, "compute_us", "update", k) for k in ("p50_us", "p99_us")], 2),
        ),
    ]


def _control_rows(f: dict[str, Any]) -> list[Row]:
    runs = f.get("scenarios", {})

    def worst(kind: str, key: str) -> float | None:
        values = [r[kind][key] for r in runs.values() if kind in r]
        return max(values) if values else None

    def rmse(kind: str) -> float | None:
        v = _get(runs, "control-sec55", kind, "tracking_rmse_admissible_rad")
        return max(v) if v else None

    def tv(kind: str) -> float | None:
        v = _get(runs, "control-sec55", kind, "tau_total_variation_nm")
        return sum(v) if v else None

    def p50(kind: str) -> float | None:
        return _get(runs, "control-sec55", kind, "compute_us", "p50")

    rivals = (("PD", "pd"), ("SMC", "smc"), ("CBF-QP", "cbf_pd"))

    def versus(what: str, dissertation: str, metric: Callable[[str], float | None]) -> Row:
        """The super-twisting's figure against each rival's, one metric."""
        baseline = ", ".join(f"{name} {fmt(metric(kind))}" for name, kind in rivals)
        return Row("controller", what, dissertation, baseline, fmt(metric("super_twisting")))

    return [
        versus(
            "constraint_max, worst over the scenarios [rad] (≤ 0: never left the safe set)",
            "short transient violations tolerated",
            lambda kind: worst(kind, "constraint_max"),
        ),
        versus(
            "tracking RMSE of q_r while q_d is admissible, Sec. 5.5, worst joint [rad]",
            "small (Fig. 5.3)",
            rmse,
        ),
        versus("τ total variation, Sec. 5.5, sum over joints [N·m]", "—", tv),
        versus("shaping + controller compute p50, Sec. 5.5 [µs]", "—", p50),
    ]


def _loop_rows(f: dict[str, Any]) -> list[Row]:
    d = f.get("daemon", {})
    c, w = d.get("compute_us", {}), d.get("wake_latency_us", {})
    cpu = d.get("compute_cpu_us", {})
    base = f.get("baseline_wake_latency_us", {})
    busy = f.get("busy_loop", {})
    e, be = d.get("cycle_end_us", {}), busy.get("cycle_end_us", {})
    ls = f.get("lockstep", {})
    return [
        Row(
            "loop",
            f"realtime cycle compute p50 / p99 [µs], {fmt(f.get('seconds'))} s, plant process",
            "—",
            "—",
            fmt([c.get("p50"), c.get("p99")]),
        ),
        Row(
            "loop",
            "the same as the cycle thread's CPU time (without the host's steal) [µs]",
            "—",
            "—",
            fmt([cpu.get("p50"), cpu.get("p99")]),
        ),
        Row(
            "loop",
            "wake latency p50 / p99 [µs] (baseline: bare sleep loop, same policy)",
            "—",
            fmt([base.get("p50"), base.get("p99")]),
            fmt([w.get("p50"), w.get("p99")]),
        ),
        Row(
            "loop",
            "missed deadlines = overruns + skipped slots / cycles; final mode (baseline: bare "
            "sleep loop)",
            "—",
            fmt(f.get("baseline_missed")),
            f"{fmt(d.get('overruns'))} + {fmt(d.get('skipped_slots'))} / {fmt(d.get('cycles'))}; "
            f"{d.get('mode', '—')}",
        ),
        Row(
            "loop",
            "cycle end p50 / p99 [µs] after the deadline; missed deadlines (baseline: the sleep "
            "loop busy for the daemon's median cycle)",
            "—",
            f"{fmt([be.get('p50'), be.get('p99')])}; {fmt(busy.get('missed'))}",
            f"{fmt([e.get('p50'), e.get('p99')])}; "
            f"{fmt((d.get('overruns') or 0) + (d.get('skipped_slots') or 0))}",
        ),
        Row(
            "loop",
            "lockstep speed, × real time (whole command / cycle loop)",
            "—",
            "—",
            fmt([ls.get("realtime_factor"), ls.get("loop_realtime_factor")]),
        ),
    ]


def _bare_missed(f: dict[str, Any]) -> float | None:
    """The bare loop's missed deadlines over the soak's length (it may run shorter)."""
    missed, bare_s, soak_s = f.get("bare_missed"), f.get("bare_seconds"), f.get("seconds")
    if missed is None or not bare_s or not soak_s:
        return None
    return round(missed * soak_s / bare_s, 1)


def _soak_rows(f: dict[str, Any]) -> list[Row]:
    w, b = f.get("wake_latency_us", {}), f.get("bare_wake_latency_us", {})
    faults = f.get("faults") or []
    held = f.get("tpdo_missing") or {}  # soaks before it was recorded: —
    return [
        Row(
            "soak",
            f"{fmt(f.get('seconds', 0) / 60)} min realtime: drift [cycles], RSS growth [KiB]",
            "—",
            "—",
            f"{fmt(f.get('drift_cycles'))}, {fmt(f.get('rss_growth_kb'))}",
        ),
        Row(
            "soak",
            "missed deadlines (overruns + skipped slots); wake latency p99 / max [µs] "
            "(baseline: bare sleep loop, scaled to the soak's length)",
            "—",
            f"{fmt(_bare_missed(f))}; {fmt([b.get('p99'), b.get('max')])}",
            f"{fmt(f.get('missed'))}; {fmt([w.get('p99'), w.get('max')])}",
        ),
        Row(
            "soak",
            "final mode; faults; cycles without a current TPDO, the most of any drive (on the "
            "observer's prediction up to the hold budget)",
            "—",
            "—",
            f"{f.get('mode', '—')}; "
            + (", ".join(f"{x['fault']} at {fmt(x['t_s'])} s" for x in faults) or "none")
            + f"; {fmt(max(held.values())) if held else '—'}"
            + f" (budget {fmt(f.get('tpdo_hold_cycles'))})",
        ),
    ]


def _telemetry_rows(f: dict[str, Any]) -> list[Row]:
    s = f.get("slow_vs_off", {})
    return [
        Row("telemetry", "state samples received on loopback, 60 s at 1 kHz", "—", "—",
            f"{fmt(f.get('received_pct'))} %"),
        Row("telemetry", "the cycle's tap p50 / p99 [µs]", "—", "—",
            fmt([_get(f, "tap_us", "p50"), _get(f, "tap_us", "p99")], 2)),
        Row("telemetry", "cycle compute p99, slow subscriber ÷ telemetry off (ABBA blocks, "
            "medians)", "—",
            f"off ÷ off (noise floor): {fmt(s.get('noise_floor_p99_ratio'))}",
            fmt(s.get("compute_p99_ratio"))),
        Row("telemetry", "the record stage (tap + flight recorder) p99 in the realtime runs, "
            "slow subscriber [µs] (baseline: telemetry off)", "—",
            fmt(_get(f, "slow_vs_off", "stages_p99_us", "record", "off")),
            fmt(_get(f, "slow_vs_off", "stages_p99_us", "record", "slow"))),
        Row("telemetry", "missed deadlines (overruns + skipped slots), slow subscriber "
            "(baseline: telemetry off, as many cycles); runs that faulted", "—",
            fmt(_get(f, "slow_vs_off", "missed", "off")),
            f"{fmt(_get(f, 'slow_vs_off', 'missed', 'slow'))}; "
            + (", ".join(s.get("faulted_runs", [])) or "none")),
        Row("telemetry", "ROS 2 joint_states (rmw_zenoh keys, 100 Hz) received on loopback, "
            "60 s", "—", "—", f"{fmt(_get(f, 'ros2', 'received_pct'))} %"),
        Row("telemetry", "cycle compute p99 with the ROS 2 topics on ÷ telemetry off; missed "
            "deadlines per 1000 cycles", "—",
            f"off ÷ off (noise floor): {fmt(_get(f, 'ros2', 'noise_floor_p99_ratio'))}; "
            f"{fmt(_get(f, 'ros2', 'missed_per_1000_cycles', 'off'))}",
            f"{fmt(_get(f, 'ros2', 'compute_p99_ratio'))}; "
            f"{fmt(_get(f, 'ros2', 'missed_per_1000_cycles', 'ros2'))}"),
    ]  # fmt: skip


HEADLINES: dict[str, Callable[[dict[str, Any]], list[Row]]] = {
    "observer": _observer_rows,
    "cdi": _cdi_rows,
    "control": _control_rows,
    "loop": _loop_rows,
    "soak": _soak_rows,
    "telemetry": _telemetry_rows,
}


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(figures: dict[str, dict[str, Any]], record: dict[str, Any] | None = None) -> str:
    """docs/results.md's block: the headline table, every goal with its measured value, and
    how each benchmark ran (without the markers)."""
    lines = [render_summary(figures)]
    lines += ["", "Every goal of the issues, measured in the same run:", ""]
    lines += ["| benchmark | goal | measured | met |", "|---|---|---|---|"]
    for name in NAMES:
        for g in figures.get(name, {}).get("goals", []):
            value = fmt(g.get("value"))
            if len(value) > 300:
                value = value[:297] + "…"
            met = "met" if g.get("met") else "**not met**"
            lines.append(f"| {name} | {_cell(g['goal'])} | {_cell(value)} | {met} |")
    runs = (record or {}).get("runs", {})
    if runs:
        lines += ["", "| benchmark | command | exit | wall [s] | finished |"]
        lines.append("|---|---|---|---|---|")
        for name in NAMES:
            if name in runs:
                r = runs[name]
                lines.append(
                    f"| {name} | `{r['command']}` | {r['exit_code']} | {fmt(r['wall_s'])} "
                    f"| {r['finished']} |"
                )
    return "\n".join(lines)


def render_summary(figures: dict[str, dict[str, Any]]) -> str:
    """README's block: the headline figures beside the dissertation's and the baselines'."""
    lines = [
        "Generated by `make bench` (`safehrc bench all`) from the JSON files it leaves in "
        "`runs/bench/`; regenerate the table alone with `safehrc bench table`.",
        "",
    ]
    machine = next((f["machine"] for f in figures.values() if "machine" in f), None)
    if machine:
        lines.append(
            f"Machine: {machine.get('cpus')} CPUs, Python {machine.get('python')}, "
            f"Linux {machine.get('kernel')}."
        )
        lines.append("")
    lines += [
        "| area | what | dissertation | baseline | safehrc |",
        "|---|---|---|---|---|",
    ]
    for name in NAMES:
        if name not in figures:
            lines.append(f"| {name} | not run (no `{name}.json`) | | | |")
            continue
        try:
            rows = HEADLINES[name](figures[name])
        except (KeyError, TypeError, ValueError) as exc:
            raise BenchError(f"{name}.json: unexpected layout ({exc!r})") from exc
        for r in rows:
            cells = (r.area, r.what, r.dissertation, r.baseline, r.ours)
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def markers(name: str | None = None) -> tuple[str, str]:
    """The begin and end markers of a generated block (README's has no name)."""
    if name is None:
        return BEGIN, END
    return f"<!-- bench-all:begin {name} -->", f"<!-- bench-all:end {name} -->"


def update_block(path: Path, text: str, name: str | None = None) -> None:
    """Replace what is between a block's markers (both must be there, in order, once each)."""
    begin, end = markers(name)
    old = path.read_text(encoding="utf-8")
    if old.count(begin) != 1 or old.count(end) != 1 or old.index(begin) > old.index(end):
        raise ConfigError(str(path), "", f"one {begin} and after it one {end}")
    head, rest = old.split(begin)
    _, tail = rest.split(end)
    path.write_text(f"{head}{begin}\n{text}\n{end}{tail}", encoding="utf-8")
