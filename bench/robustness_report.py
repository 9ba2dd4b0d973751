"""The robustness bench's Markdown report, from the report dictionary of its run."""
import math


def markdown(r):
    lines = [f"# Robustness benchmark ({r['date']})", "",
             f"Command: `{r['command']}`  ", f"Machine: {r['machine']}  ",
             f"Load average at start / end: {r['load_start']} / {r['load_end']}", ""]
    if "adversarial" in r:
        lines += _adversarial_lines(r)
    if r["floods"]:
        lines += _flood_lines(r)
    if "stream" in r:
        lines += _stream_lines(r)
    lines += ["## Memory and exit", "",
              f"RSS after warm-up {r['rss']['start_mib']:.1f} MiB, at the end "
              f"{r['rss']['end_mib']:.1f} MiB, peak {r['rss']['peak_mib']:.1f} MiB: growth "
              f"{r['rss']['growth_mib']:.1f} MiB over {r['rss']['seconds']:.0f} s.  ",
              f"Exit code on SIGINT: {r['exit_sigint']}."]
    if "sigterm" in r:
        lines.append(f"On SIGTERM during a solve: {r['sigterm']['exit_code']} (answers "
                     f"{r['sigterm']['answers']}).")
    lines.append("")
    return "\n".join(lines)


def _adversarial_lines(r):
    a = r["adversarial"]
    lines = ["## Adversarial requests (panda, over DDS, garbage on both topics)", "",
             "| requests | answered | false successes | undocumented codes | disallowed codes "
             "| node crashes | trajectories checked | points | bad points |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
             f"| {a['requests']} | {a['requests'] - a['unanswered']} | {a['false_successes']} "
             f"| {a['undocumented_codes']} | {a['disallowed_codes']} "
             f"| {0 if r['node_alive_after_all'] else 1} "
             f"| {a['trajectories_checked']['trajectories']} "
             f"| {a['trajectories_checked']['points']} "
             f"| {a['trajectories_checked']['bad_points']} |", "",
             f"Codes: {a['codes']}; {a['seconds']:.1f} s.", ""]
    return lines


def _flood_lines(r):
    lines = ["## Service floods", "",
             "| rate req/s x s | clients | sent | answered | unanswered (drop rate) "
             "| later than timeout + 50 ms (client / in node) | busy | solved "
             "| taken by node /s | throughput /s | latency median / p99 / max ms "
             "| node / clients CPU cores |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for f in r["floods"]:
        lat = f["latency_all"]
        lines.append(
            f"| {f['rate_requested']:g} x {f['seconds']:g} | {f['clients']} | {f['sent']} "
            f"| {f['answered']} | {f['unanswered']} ({100 * f['drop_rate']:.2f} %) "
            f"| {f['answered_late']} / {f['node_late']} | {f['node_busy']} "
            f"| {f['node_solved']} | {f['node_taken_per_s']:.0f} "
            f"| {f['node_throughput_per_s']:.0f} "
            f"| {lat.get('median_ms', math.nan):.1f} / {lat.get('p99_ms', math.nan):.1f} / "
            f"{lat.get('max_ms', math.nan):.1f} "
            f"| {f['node_cpu_cores']:.2f} / {f['clients_cpu_cores']:.2f} |")
    return lines + [""]


def _stream_lines(r):
    s = r["stream"]
    n = s["node"]
    return ["## target_pose burst", "",
              "| rate x s | sent | received | solved | superseded | stale | failed "
              "| trajectories | bad points | last reaches last target |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
              f"| {s['rate_hz']:g} Hz x {s['seconds']:g} s | {s['sent']} "
              f"| {n['targets_received']} | {n['targets_solved']} | {n['targets_superseded']} "
              f"| {n['targets_stale']} | {n['targets_failed']} "
              f"| {s['trajectories_checked']['trajectories']} "
              f"| {s['trajectories_checked']['bad_points']} "
              f"| {s['last_trajectory_reaches_last_target']} |", ""]
