"""The graph on one screen: every node's /diagnostics (diagnostic_msgs/DiagnosticArray), summarised once a
second, what `make demo` prints.

Two tables: the outputs (pose monitors' figures: rate, frame-to-output latency, fail-safe resets,
teleports per minute, residual mean and p95, error against the bag's ground truth; other nodes' output
rates), and the processes (CPU % of each process, from its nodes' diagnostics). Then one line per node
that is not OK. With `json_out` set, the medians over the run so far go to a JSON file after every summary
(replaced whole, never half written) and once more at the end: benchmarks/pipeline.py reads it, and a test
can wait on it (every output published) instead of a fixed duration.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from physpose.interfaces.messages import DiagnosticArray
from physpose.node import Node, NodeOptions, ParameterError, param
from physpose.qos import QoS

__all__ = ["Summary", "SummaryParams", "read_medians", "summary_table"]

LEVELS = ("OK", "WARN", "ERROR", "STALE")
CUMULATIVE = ("fail-safe resets",)  # counts since the start: the run's value is the largest, not the median
SINCE_START = ("teleports/min",)  # rates over the run so far: the run's value is the last
# the output table's columns (a pose monitor's figures)
OUTPUT_COLUMNS = (
    "rate Hz",
    "latency p50 ms",
    "latency p99 ms",
    "fail-safe resets",
    "teleports/min",
    "residual BW",
    "residual p95 BW",
    "MPJPE mm",
)
# outputs worth a row when a node publishes them (topic suffixes), besides the pose monitors' rows
OUTPUT_TOPICS = (
    "/pose_forecast",
    "/pose_forecasts",
    "/trajectories",
    "/decision",
    "/objects",
    "/people",
    "/humans/bodies/tracked",
    "/ego/optical_flow",
    "/cam0/detections",
)


@dataclass
class SummaryParams:
    report_s: float = param(
        1.0, "seconds between summaries (of the node's clock: wall time unless use_sim_time)", above=0.0
    )
    json_out: str = param("", "write the run's medians so far here after every summary and at the end (empty: do not)")
    print_summary: bool = param(True, "print the summary block")


def _float(text: object) -> float | None:
    try:
        return float(str(text))
    except ValueError:
        return None


class Summary(Node):
    Params = SummaryParams
    params: SummaryParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("summary", options)
        out = self.params.json_out
        if out and not Path(out).parent.is_dir():
            raise ParameterError(f"parameter json_out: {out}: its folder {Path(out).parent} does not exist")
        self.latest: dict[str, dict[str, Any]] = {}  # node -> level, message, values
        self.history: dict[tuple[str, str], list[float]] = {}  # (row, column) -> values over the run
        self.started: set[str] = set()  # outputs that have had a message
        self.process_nodes: dict[str, set[str]] = {}  # pid -> every node seen in that process
        self.blocks: list[str] = []
        self._start = time.monotonic()
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, QoS(depth=100))
        self.create_timer(self.params.report_s, self._tick)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.latest[status.name] = {"level": int(status.level), "message": status.message, "values": values}

    def _tick(self) -> None:
        rows = summary_rows(self.latest)
        for row, columns in rows["outputs"].items():
            if (_float(columns.get("rate Hz", "")) or 0.0) > 0:
                self.started.add(row)  # the run's figures of an output count from its first message on
            if row not in self.started:
                continue
            for column, value in columns.items():
                v = _float(value)
                if v is not None:
                    self.history.setdefault((row, column), []).append(v)
        for pid, proc in rows["processes"].items():
            self.process_nodes.setdefault(pid, set()).update(proc["nodes"])
        if self.started:  # CPU counts from the first output on too (a player may wait for its subscribers)
            for pid, proc in rows["processes"].items():
                self.history.setdefault((f"pid {pid}", "cpu %"), []).append(proc["cpu %"])
            for name, cpu in rows["node_cpu"].items():
                self.history.setdefault((f"node {name}", "callback cpu %"), []).append(cpu)
            for name, counts in rows["per_frame"].items():
                for key, v in counts.items():
                    self.history.setdefault((f"node {name}", key), []).append(v)
            for pid, threads in rows["threads"].items():
                for label, cpu in threads.items():
                    self.history.setdefault((f"pid {pid}", f"thread {label} cpu %"), []).append(cpu)
        block = summary_table(rows, time.monotonic() - self._start)
        self.blocks.append(block)
        if self.params.print_summary:
            print(block, flush=True)
        self._write_json()

    def medians(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for (row, column), values in sorted(self.history.items()):
            if column in CUMULATIVE:
                value = max(values)
            elif column in SINCE_START:
                value = values[-1]
            else:
                value = float(np.median(values))
            if row.startswith("pid "):  # a process by its nodes: the first of them by name, and how many
                nodes = sorted(self.process_nodes.get(row.removeprefix("pid "), set()))
                row = f"process {_process_label(nodes)}" if nodes else row
            out.setdefault(row, {})[column] = round(value, 2)
        return out

    def _write_json(self) -> None:
        """The medians so far to `json_out`, through a file beside it renamed over it: a reader sees the old
        whole file or the new one."""
        if not self.params.json_out:
            return
        data = {
            "medians": self.medians(),
            "seconds": round(time.monotonic() - self._start, 1),
            "nodes": sorted(self.latest),
        }
        path = Path(self.params.json_out)
        part = path.with_name(f".{path.name}.part")
        part.write_text(json.dumps(data, indent=1) + "\n")
        os.replace(part, path)

    def destroy_node(self) -> None:
        self._write_json()
        super().destroy_node()


def read_medians(path: Path) -> dict[str, dict[str, float]]:
    """The medians a summary's `json_out` holds so far (row -> column -> value); {} before its first write."""
    return json.loads(path.read_text())["medians"] if path.exists() else {}  # type: ignore[no-any-return]


def _process_label(nodes: list[str]) -> str:
    """A process by its nodes: the first of them by name, and how many more."""
    return f"{nodes[0]} +{len(nodes) - 1}"


def summary_rows(latest: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Output rows (row -> column -> text), processes (pid -> cpu % and its nodes) and problems (text)."""
    outputs: dict[str, dict[str, str]] = {}
    processes: dict[str, dict[str, Any]] = {}
    node_cpu: dict[str, float] = {}
    threads: dict[str, dict[str, float]] = {}
    per_frame: dict[str, dict[str, float]] = {}
    problems = []
    for name, entry in sorted(latest.items()):
        values = entry["values"]
        if "output" in values:  # a pose monitor
            row = {k: v for k, v in values.items() if k in OUTPUT_COLUMNS}
            outputs[str(values["output"])] = row
        for key, value in values.items():
            topic = key.removesuffix(" published/s")
            if key.endswith(" published/s") and topic.endswith(OUTPUT_TOPICS) and _float(value) is not None:
                outputs.setdefault(topic, {})["rate Hz"] = value
        pid, cpu = values.get("pid"), _float(values.get("process cpu %", ""))
        if pid is not None and cpu is not None:
            proc = processes.setdefault(str(pid), {"cpu %": cpu, "nodes": []})
            proc["nodes"].append(name)
        if (own := _float(values.get("callback cpu %", ""))) is not None:
            node_cpu[name] = own
        for key, value in values.items():
            if key.endswith(" per frame") and (v := _float(value)) is not None:
                per_frame.setdefault(name, {})[key] = v  # people per frame, bodies per frame
        if pid is not None:
            for key, value in values.items():
                if key.startswith("thread ") and key.endswith(" cpu %") and (v := _float(value)) is not None:
                    threads.setdefault(str(pid), {})[key.removeprefix("thread ").removesuffix(" cpu %")] = v
        if entry["level"] != 0:
            problems.append(f"{LEVELS[min(entry['level'], 3)]} {name}: {entry['message']}")
    return {
        "outputs": outputs,
        "processes": processes,
        "node_cpu": node_cpu,
        "threads": threads,
        "per_frame": per_frame,
        "problems": problems,
        "nodes": len(latest),
    }


def summary_table(rows: dict[str, Any], seconds: float) -> str:
    columns = OUTPUT_COLUMNS
    width = max([24, *(len(r) + 2 for r in rows["outputs"])])
    lines = [
        f"== physpose: {rows['nodes']} nodes, {seconds:.0f} s " + "=" * 40,
        "output".ljust(width) + "".join(c.rjust(17) for c in columns),
    ]
    for row, values in rows["outputs"].items():
        lines.append(row.ljust(width) + "".join(str(values.get(c, "")).rjust(17) for c in columns))
    total = sum(p["cpu %"] for p in rows["processes"].values())
    procs = ", ".join(f"{_process_label(p['nodes'])}: {p['cpu %']:.0f}%" for p in rows["processes"].values())
    lines.append(f"cpu: {total:.0f}% of one core in all ({procs})")
    busiest = sorted(rows["node_cpu"].items(), key=lambda kv: -kv[1])[:5]
    if busiest:
        lines.append("busiest nodes (their callbacks' cpu %): " + ", ".join(f"{n} {c:.0f}" for n, c in busiest))
    lines += rows["problems"] or ["all nodes OK"]
    return "\n".join(lines)
