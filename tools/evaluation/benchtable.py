"""The benchmark's figures (`sonarnav bench --json FILE`) as the Markdown tables of docs/speed.md:
`sonarnav bench --table FILE` prints them, `--table FILE --into DOC` writes them into DOC
between its BEGIN and END markers, so the docs always show one run's figures, as measured."""

from __future__ import annotations

from pathlib import Path

BEGIN = "<!-- sonarnav bench --table: begin -->"
END = "<!-- sonarnav bench --table: end -->"


def _cell(v: dict) -> tuple[str, str, str]:
    """A measurement's median, its tail and its count, with their units."""
    if "median_ms" in v:
        return f"{v['median_ms']:.3g} ms", f"p95 {v['p95_ms']:.3g} ms", str(v["n"])
    if "median_us" in v:
        return f"{v['median_us']:.3g} µs", f"p95 {v['p95_us']:.3g} µs", str(v["n"])
    if "median_s" in v:
        return f"{v['median_s']:.3g} s", f"p95 {v['p95_s']:.3g} s", str(v["n"])
    return f"{v['median_x']:.3g}× real time", f"slowest 5 %: {v['p5_x']:.3g}×", str(v["n"])


def _measurements(section: dict) -> list[tuple[str, dict]]:
    return [(k, v) for k, v in section.items()
            if isinstance(v, dict) and ({"median_ms", "median_us", "median_s", "median_x"} & set(v))]


def _words(key: str) -> str:
    return key.replace("_", " ")


def table(report: dict) -> str:
    """Two tables: every measurement (median, tail, samples), and each benchmark's ratios
    to its reference in the same run and its target; then the machine, in one line."""
    rows = ["| benchmark (`--only`) | measurement | median | tail | n |", "|---|---|---|---|---|"]
    verdicts = ["| benchmark | what it measures | figures and ratios (same run) | target |", "|---|---|---|---|"]
    for name, section in report.items():
        if name == "machine" or not isinstance(section, dict):
            continue
        only = name.replace("_", "-")
        for key, v in _measurements(section):
            rows.append(f"| {only} | {_words(key)} | " + " | ".join(_cell(v)) + " |")
        for service, kb in section.get("resident_memory_kb", {}).items():
            since = "after the first minute" if "settled_kb" in kb else "from the start"
            growth = (kb["last_kb"] - kb.get("settled_kb", kb["first_kb"])) / 1024
            rows.append(f"| {only} | {service}: resident memory at the end, and its growth {since} "
                        f"| {kb['last_kb'] / 1024:.1f} MB | {growth:+.1f} MB | |")
        ratios = [f"{_words(k)}: {v}" for k, v in section.get("figures", {}).items()]
        ratios += [f"{_words(k[len('ratio_'):])}: {v}×" for k, v in section.items() if k.startswith("ratio")]
        ratios += [f"{_words(k)}: {v}" for k, v in section.items() if k.startswith("kept_up_at")]
        target = section.get("target")
        verdict = f"{target}: {'met' if section.get('met') else 'not met'}" if target else ""
        verdicts.append(f"| {only} | {section.get('what', '')} | {'; '.join(ratios)} | {verdict} |")
    machine = report.get("machine", {})
    where = ", ".join(f"{k} {v}" for k, v in machine.items())
    return "\n".join(rows) + "\n\n" + "\n".join(verdicts) + f"\n\nMeasured on: {where}.\n"


def write_into(doc: Path, report: dict) -> None:
    """Replaces what lies between the markers in `doc` with `table(report)`."""
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise ValueError(f"{doc} has no {BEGIN} ... {END} markers to write the tables between")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(f"{head}{BEGIN}\n{table(report)}{END}{tail}")


def written(doc: Path) -> str:
    """What lies between the markers in `doc` now."""
    return doc.read_text().split(BEGIN, 1)[1].split(END, 1)[0].strip("\n") + "\n"
