#!/usr/bin/env python3
"""Benchmark result files and the generated tables of docs/benchmarks.md.

Result files live in benchmarks/results/, one per recorded run, named <date>-<host>.json (with
the start time, THHMM, after the date when a day holds several runs). The schema is described
in benchmarks/results/README.md. This script

  (default)        rewrites every generated block of docs/benchmarks.md: the current table of
                   each suite, from the newest result file that holds the suite;
  --check          exits with status 1 (and a diff) if the page is not what it would write;
  --import ...     makes a result file from a run's output, then renders the page:
                     SUITE=FILE.json  Google Benchmark JSON (--benchmark_out_format=json)
                     SUITE=FILE.txt   text output of bench_gemm or torch_compare.py
                   A suite given several JSON files gets the rows of all (later ones win).
                   A torch_compare.py output holds two tables: the second becomes the suite
                   SUITE_threads. Existing suites of the output file are kept unless replaced.

Standard library only. Examples:

  benchmarks/render_benchmarks_page.py --check
  benchmarks/render_benchmarks_page.py --import core=build/bench/bench_core.json \
      nn=build/bench/bench_nn.json --build build
"""
import argparse
import datetime
import difflib
import glob
import json
import os
import re
import socket
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")
PAGE = os.path.join(ROOT, "docs", "benchmarks.md")
SCHEMA = "cvgnn-benchmark-results/1"

BEGIN = re.compile(r"^<!-- BEGIN GENERATED TABLE: ([a-z0-9_]+) -->$")
END = "<!-- END GENERATED TABLE -->"

# ---------------------------------------------------------------------------------------------
# Parsing tables (the markdown tables torch_compare.py prints, bench_gemm's text table)

# Header cells that hold two figures "a / b" (or "a, b"): where each goes.
SPLIT = {
    "check (output / grads rel. err)": ("values", ["check_output", "check_grads"]),
    "peak RSS cvgnn / torch T=1": ("values", ["rss_cvgnn_mib", "rss_torch_t1_mib"]),
    "floor fwd / step": ("values", ["floor_fwd", "floor_step"]),
    "cvgnn / floor": ("ratio", ["floor_fwd", "floor_step"]),
    "cvgnn / floor (fwd / step)": ("ratio", ["floor_fwd", "floor_step"]),
    "T=1 / floor fwd, step": ("ratio", ["floor_fwd", "floor_step"]),
    "before: cvgnn / Eigen": ("values", ["before_cvgnn_gflops", "before_eigen_gflops"]),
    "with contraction: cvgnn / Eigen": ("values", ["contracted_cvgnn_gflops",
                                                   "contracted_eigen_gflops"]),
    "hand-fused wall / CPU (us)": ("values", ["fused_wall_us", "fused_cpu_us"]),
    "MessagePassing wall / CPU (us)": ("values", ["generic_wall_us", "generic_cpu_us"]),
}
# Header cells whose key is not their slug.
KEYS = {
    "cvgnn GFLOP/s": ("values", "cvgnn_gflops"),
    "plain Eigen GFLOP/s": ("values", "eigen_gflops"),
    "fwd speed-up": ("ratio", "fwd_speedup"),
    "step speed-up": ("ratio", "step_speedup"),
    "step ratio": ("ratio", "step_speedup"),
    "unfused / fused": ("ratio", "unfused_vs_fused"),
    "generic / fused (CPU)": ("ratio", "generic_vs_fused_cpu"),
}
# The key of a "ratio" column, after the column it compares.
RATIO_AFTER = {"eigen_gflops": "cvgnn_vs_eigen"}
NUMBER = re.compile(r"^-?\d+(\.\d+)?(e[-+]?\d+)?$")


def slug(text):
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def number(text):
    text = text.strip()
    if not NUMBER.match(text):
        return None
    value = float(text)
    return int(value) if re.match(r"^-?\d+$", text) else value


def cell_value(text):
    """(kind, value, format): a number, a ratio ("16.9x", "99%") or the text itself."""
    text = text.strip().replace("**", "")
    if text.endswith("x") and number(text[:-1]) is not None:
        return "ratio", number(text[:-1]), "x"
    if text.endswith("%") and number(text[:-1]) is not None:
        return "ratio", round(number(text[:-1]) / 100, 4), "%"
    if number(text) is not None:
        return "values", number(text), None
    return "values", text, None


def split_cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def table_suite(header, rows, unit):
    """A suite from a markdown table: its column layout and one row per line."""
    columns, out_rows = [], []
    previous = None
    for i, label in enumerate(header[1:], start=1):
        if label in SPLIT:
            section, keys = SPLIT[label]
            sep = ", " if "," in label else " / "
            columns.append({"label": label, "keys": [section + "." + k for k in keys],
                            "sep": sep})
        elif label == "ratio":
            key = "ratio." + RATIO_AFTER.get(previous, previous or "ratio%d" % i)
            columns.append({"label": label, "keys": [key]})
        else:
            section, key = KEYS.get(label, ("values", slug(label)))
            columns.append({"label": label, "keys": [section + "." + key]})
            previous = key
    for cells in rows:
        row = {"name": cells[0].replace("**", ""), "unit": unit, "values": {}}
        for column, text in zip(columns, cells[1:]):
            if not text.strip():
                continue
            parts = [text] if len(column["keys"]) == 1 else re.split(r" / |, ", text)
            if len(parts) != len(column["keys"]):
                parts = [text]
                keys = ["values." + column["keys"][0].split(".", 1)[1]]
            else:
                keys = column["keys"]
            for key, part in zip(keys, parts):
                kind, value, fmt = cell_value(part)
                section, name = key.split(".", 1)
                if kind == "ratio" or section == "ratio":
                    if not isinstance(value, (int, float)):  # a remark in a ratio column
                        row["values"]["ratio_" + name] = value
                        continue
                    row.setdefault("ratio", {})[name] = value
                    column["format"] = fmt or column.get("format", "x")
                    column["keys"] = [k if k != key else "ratio." + name
                                      for k in column["keys"]]
                else:
                    row["values"][name] = value
        out_rows.append(row)
    return {"unit": unit, "columns": columns, "rows": out_rows}


def markdown_tables(lines):
    """Every markdown table in `lines`, as (header cells, list of row cells)."""
    tables, i = [], 0
    while i < len(lines):
        line = lines[i].strip()
        if line.startswith("|") and i + 1 < len(lines) and re.match(r"^\|[ :|-]+\|$",
                                                                       lines[i + 1].strip()):
            header = split_cells(line)
            rows, i = [], i + 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append(split_cells(lines[i]))
                i += 1
            tables.append((header, rows))
        else:
            i += 1
    return tables


GEMM_ROW = re.compile(r"^\s*(complex<float>|complex<double>|float|double)\s+(\d+x\d+x\d+"
                      r"(?: fwd\+bwd)?)\s+([\d.]+)\s+([\d.]+)\s+(\d+)%\s*$")


def gemm_suite(lines):
    """bench_gemm's table ("type  m x k x n  cvgnn GFLOP/s  Eigen GFLOP/s  ratio") and peaks."""
    rows, peaks = [], {}
    for line in lines:
        m = GEMM_ROW.match(line)
        if m:
            rows.append({"name": m.group(1) + " " + m.group(2), "unit": "GFLOP/s",
                         "values": {"cvgnn_gflops": float(m.group(3)),
                                    "eigen_gflops": float(m.group(4))},
                         "ratio": {"cvgnn_vs_eigen": round(int(m.group(5)) / 100, 4)}})
        m = re.search(r"copy bandwidth.*: ([\d.]+) GB/s", line)
        if m:
            peaks["copy_bandwidth_gbs"] = float(m.group(1))
        m = re.search(r"peaks for the floors: GEMM ([\d.]+) GFLOP/s.*memory ([\d.]+) GB/s", line)
        if m:
            peaks["gemm_peak_gflops"] = float(m.group(1))
            peaks["memory_gbs"] = float(m.group(2))
    if not rows:
        return None
    suite = {"unit": "GFLOP/s", "columns": GEMM_COLUMNS, "rows": rows}
    if peaks:
        suite["peaks"] = peaks
    return suite


GEMM_COLUMNS = [{"label": "cvgnn GFLOP/s", "keys": ["values.cvgnn_gflops"]},
                {"label": "plain Eigen GFLOP/s", "keys": ["values.eigen_gflops"]},
                {"label": "cvgnn / Eigen", "keys": ["ratio.cvgnn_vs_eigen"], "format": "%"}]


def google_benchmark_suite(data):
    """A suite from Google Benchmark's JSON output: one row per benchmark (with repetitions,
    the median aggregate only)."""
    rows, counters = [], []
    skip = {"name", "run_name", "run_type", "repetitions", "repetition_index", "threads",
            "iterations", "real_time", "cpu_time", "time_unit", "family_index",
            "per_family_instance_index", "aggregate_name", "aggregate_unit", "error_occurred",
            "error_message", "label"}
    benchmarks = data.get("benchmarks", [])
    has_median = any(b.get("aggregate_name") == "median" for b in benchmarks)
    for b in benchmarks:
        if has_median != (b.get("run_type") == "aggregate"):
            continue
        if has_median and b.get("aggregate_name") != "median":
            continue
        row = {"name": b.get("run_name", b["name"]), "unit": b.get("time_unit", "ns"),
               "values": {"cpu_time": float("%.4g" % b["cpu_time"]),
                          "real_time": float("%.4g" % b["real_time"]),
                          "iterations": b.get("iterations")}}
        for key, value in b.items():
            if key not in skip and isinstance(value, (int, float)):
                row["values"][key] = float("%.4g" % value)
                if key not in counters:
                    counters.append(key)
        rows.append(row)
    columns = [{"label": "CPU time", "keys": ["values.cpu_time"], "format": "time"},
               {"label": "wall time", "keys": ["values.real_time"], "format": "time"},
               {"label": "iterations", "keys": ["values.iterations"]}]
    columns += [{"label": c, "keys": ["values." + c], "format": "si"} for c in counters]
    return {"name_label": "benchmark", "columns": columns, "rows": rows}


def merge_suites(first, second):
    """`second`'s rows replace `first`'s of the same name; new rows and columns are added."""
    names = {row["name"]: i for i, row in enumerate(first["rows"])}
    for row in second["rows"]:
        if row["name"] in names:
            first["rows"][names[row["name"]]] = row
        else:
            first["rows"].append(row)
    labels = [c["label"] for c in first.get("columns", [])]
    for column in second.get("columns", []):
        if column["label"] not in labels:
            first.setdefault("columns", []).append(column)
    return first


# ---------------------------------------------------------------------------------------------
# Result files


def dump_result(data, indent=""):
    """JSON text of a result file: nested objects indented, every row and column on one line."""
    step = indent + "  "
    if isinstance(data, dict) and data:
        items = []
        for key, value in data.items():
            if key in ("rows", "columns") and isinstance(value, list):
                inner = ",\n".join(step + "  " + json.dumps(v, ensure_ascii=False)
                                    for v in value)
                text = "[\n%s\n%s]" % (inner, step) if value else "[]"
            elif key == "notes" and isinstance(value, list):
                inner = ",\n".join(step + "  " + json.dumps(v, ensure_ascii=False)
                                    for v in value)
                text = "[\n%s\n%s]" % (inner, step) if value else "[]"
            else:
                text = dump_result(value, step)
            items.append("%s%s: %s" % (step, json.dumps(key), text))
        return "{\n%s\n%s}" % (",\n".join(items), indent)
    return json.dumps(data, ensure_ascii=False)


def load_results(directory=RESULTS):
    results = []
    for path in sorted(glob.glob(os.path.join(directory, "*.json"))):
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
        if data.get("schema") != SCHEMA:
            raise SystemExit("%s: not a result file of schema %s" % (path, SCHEMA))
        results.append((path, data))
    # Newest last: by date, then start time, then file name.
    results.sort(key=lambda r: (r[1]["date"], r[1].get("time", ""), os.path.basename(r[0])))
    return results


def newest_by_suite(results):
    newest = {}
    for path, data in results:
        for name in data.get("suites", {}):
            newest[name] = (path, data)
    return newest


def fmt_value(value, fmt=None, unit=None):
    if value is None:
        return ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if fmt == "time":  # three significant digits in the largest unit that keeps the value >= 1
        units = ["ns", "us", "ms", "s"]
        i = units.index(unit) if unit in units else len(units) - 1
        while value >= 1000 and i + 1 < len(units):
            value, i = value / 1000, i + 1
        return ("%.3g" % value if value < 1000 else "%d" % round(value)) + " " + units[i]
    if fmt == "si":
        for factor, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
            if abs(value) >= factor:
                return "%.4g%s" % (value / factor, prefix)
        return "%.4g" % value
    if fmt == "%":
        return "%d%%" % round(value * 100)
    text = repr(value) if isinstance(value, float) else str(value)
    return text + "x" if fmt == "x" else text


def lookup(row, key):
    if key == "unit":
        return row.get("unit")
    section, name = key.split(".", 1)
    value = row.get(section, {}).get(name)
    if value is None and section == "ratio":
        value = row.get("values", {}).get("ratio_" + name)
    return value


def render_suite(name, path, data):
    suite = data["suites"][name]
    columns = suite.get("columns")
    if not columns:  # every value, then every ratio, in order of first appearance
        keys = []
        for row in suite["rows"]:
            for section in ("values", "ratio"):
                for k in row.get(section, {}):
                    if section + "." + k not in keys:
                        keys.append(section + "." + k)
        columns = [{"label": k.split(".", 1)[1] + (" ratio" if k.startswith("ratio") else ""),
                    "keys": [k], "format": "x" if k.startswith("ratio") else None}
                   for k in keys] + [{"label": "unit", "keys": ["unit"]}]
    first = suite.get("name_label", "benchmark")
    lines = ["| " + " | ".join([first] + [c["label"] for c in columns]) + " |",
             "|" + "---|" * (len(columns) + 1)]
    for row in suite["rows"]:
        cells = [row["name"]]
        for c in columns:
            fmt = c.get("format")
            parts = [fmt_value(lookup(row, k), fmt if k.startswith("ratio") or fmt in
                               ("time", "si") else None, row.get("unit")) for k in c["keys"]]
            cells.append(c.get("sep", " / ").join(parts) if any(parts) else "")
        lines.append("| " + " | ".join(cells) + " |")
    out = ["", "Source: `%s`." % os.path.relpath(path, ROOT)]
    if suite.get("command"):
        out.append("Command: `%s`." % suite["command"])
    unit = suite.get("unit")
    if unit:
        out.append("Unit: %s." % unit)
    peaks = suite.get("peaks")
    if peaks:
        names = {"gemm_peak_gflops": "GEMM peak %s GFLOP/s", "memory_gbs": "memory %s GB/s",
                 "copy_bandwidth_gbs": "copy bandwidth %s GB/s"}
        if peaks.get("copy_bandwidth_gbs") == peaks.get("memory_gbs"):
            peaks = {k: v for k, v in peaks.items() if k != "copy_bandwidth_gbs"}
        out.append("Peaks of the run: " + ", ".join(names.get(k, k + " %s") % fmt_value(v)
                                                    for k, v in peaks.items()) + ".")
    return out + [""] + lines + [""]


def render_page(text, results):
    newest = newest_by_suite(results)
    out, lines, i = [], text.split("\n"), 0
    while i < len(lines):
        m = BEGIN.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        name = m.group(1)
        out.append(lines[i])
        j = i + 1
        while j < len(lines) and lines[j] != END:
            j += 1
        if j == len(lines):
            raise SystemExit("docs/benchmarks.md: no %r after the block of %s" % (END, name))
        if name not in newest:
            raise SystemExit("docs/benchmarks.md: no result file holds the suite %r" % name)
        out.extend(render_suite(name, *newest[name]))
        out.append(END)
        i = j + 1
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# Importing a run


def build_description(build):
    """Compiler and flags from a CMake build directory's cache."""
    cache = {}
    path = os.path.join(build, "CMakeCache.txt")
    if os.path.exists(path):
        for line in open(path, encoding="utf-8", errors="replace"):
            m = re.match(r"^([A-Za-z_]+):[A-Z]+=(.*)$", line.strip())
            if m:
                cache[m.group(1)] = m.group(2)
    compiler = cache.get("CMAKE_CXX_COMPILER", "c++")
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                                 check=False).stdout.split("\n")[0]
    except OSError:
        version = compiler
    flags = "CMAKE_BUILD_TYPE=%s, CVGNN_NATIVE=%s" % (cache.get("CMAKE_BUILD_TYPE", "?"),
                                                     cache.get("CVGNN_NATIVE", "?"))
    return version, flags


def git_commit():
    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "-uno"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def machine_description():
    model, cpus = "unknown CPU", os.cpu_count()
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return "%s, %s logical CPUs" % (model, cpus)


def import_run(specs, args):
    now = datetime.datetime.now(datetime.timezone.utc)
    suites, context, notes = {}, {}, []
    for spec in specs:
        name, _, path = spec.partition("=")
        if not path:
            raise SystemExit("--import takes SUITE=FILE, not %r" % spec)
        text = open(path, encoding="utf-8").read()
        if path.endswith(".json"):
            data = json.loads(text)
            context = data.get("context", context)
            suite = google_benchmark_suite(data)
            suites[name] = merge_suites(suites[name], suite) if name in suites else suite
            continue
        lines = text.split("\n")
        # The lines around the tables (versions, rounds, checks) become the file's notes.
        notes.extend("%s: %s" % (name, line.strip()) for line in lines
                     if line.strip() and not line.strip().startswith("|")
                     and not GEMM_ROW.match(line) and not line.startswith("type "))
        gemm = gemm_suite(lines)
        if gemm:
            suites[name] = gemm
            continue
        tables = markdown_tables(lines)
        if not tables:
            raise SystemExit("%s: neither a GEMM table nor a markdown table" % path)
        for k, (header, rows) in enumerate(tables):
            timed = "cvgnn fwd" in header or "fwd T=1" in header
            suite = table_suite(header, rows, "us" if timed else None)
            suite["name_label"] = header[0]
            if suite["unit"] is None:
                del suite["unit"]
            suites[name if k == 0 else "%s_threads" % name if k == 1 else "%s_%d" % (name, k)] = \
                suite
    # The floors of a comparison come from the peaks of the GEMM run imported with it.
    peaks = [s["peaks"] for s in suites.values() if "peaks" in s]
    for suite_name, suite in suites.items():
        if peaks and suite_name.startswith("compare") and "peaks" not in suite:
            suite["peaks"] = dict(peaks[0])
    if args.command:
        for suite in suites.values():
            suite["command"] = args.command
    compiler, flags = build_description(args.build)
    host = args.host or socket.gethostname().split(".")[0]
    date = now.strftime("%Y-%m-%d")
    out = args.out or os.path.join(RESULTS, "%s-%s.json" % (date, slug(host).replace("_", "-")))
    result = {}
    if os.path.exists(out):
        with open(out, encoding="utf-8") as f:
            result = json.load(f)
    result.update({
        "schema": SCHEMA,
        "date": result.get("date", date),
        "time": result.get("time", now.strftime("%H:%M")),
        "host": host,
        "machine": args.machine or result.get("machine") or machine_description(),
        "compiler": compiler,
        "build_flags": flags,
        "threads": args.threads if args.threads is not None else context.get("num_cpus_used", 1),
        "commit": git_commit(),
    })
    if context:
        result["context"] = {k: context[k] for k in ("host_name", "num_cpus", "mhz_per_cpu",
                                                     "load_avg") if k in context}
    result.setdefault("notes", [])
    result["notes"].extend(notes + (args.note or []))
    result.setdefault("suites", {}).update(suites)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w", encoding="utf-8") as f:
        f.write(dump_result(result) + "\n")
    print("wrote %s (%s)" % (os.path.relpath(out, ROOT), ", ".join(sorted(suites))))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if docs/benchmarks.md is not what this script would write")
    ap.add_argument("--page", default=PAGE)
    ap.add_argument("--results", default=RESULTS)
    ap.add_argument("--import", dest="imports", nargs="+", metavar="SUITE=FILE")
    ap.add_argument("--out", help="result file to write (default results/<date>-<host>.json)")
    ap.add_argument("--host", help="short machine name for the file name (default: hostname)")
    ap.add_argument("--machine", help="machine description (default: /proc/cpuinfo's model)")
    ap.add_argument("--build", default=os.path.join(ROOT, "build"),
                    help="build directory whose CMakeCache.txt names compiler and flags")
    ap.add_argument("--threads", type=int, help="thread count of the run")
    ap.add_argument("--command", help="the command that produced the imported output")
    ap.add_argument("--note", action="append", help="a note for the result file")
    ap.add_argument("--no-render", action="store_true", help="with --import: only write the file")
    args = ap.parse_args()

    if args.imports:
        import_run(args.imports, args)
        if args.no_render:
            return 0
    with open(args.page, encoding="utf-8") as f:
        text = f.read()
    rendered = render_page(text, load_results(args.results))
    if args.check:
        if rendered != text:
            sys.stdout.writelines(difflib.unified_diff(
                text.splitlines(True), rendered.splitlines(True), "docs/benchmarks.md",
                "docs/benchmarks.md (generated)"))
            print("\ndocs/benchmarks.md is out of date: run benchmarks/render_benchmarks_page.py")
            return 1
        return 0
    if rendered != text:
        with open(args.page, "w", encoding="utf-8") as f:
            f.write(rendered)
        print("rendered %s" % os.path.relpath(args.page, ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
