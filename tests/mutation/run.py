"""Run the mutation groups of ``mutation.toml`` with mutmut 3 and summarise the results per module.

Usage (from the repository root)::

    python tests/mutation/run.py [GROUP ...] [--out out/mutation] [--fresh | --survivors] [--summary-only]

Each group runs in its own copy of the repository (``<out>/<group>``: ``src``, ``tests``, ``pyproject.toml``
with a ``[tool.mutmut]`` section written for the group), so that a group's mutants run only its tests.
mutmut keeps its results there; a second run resumes (``--fresh`` starts over). The summary, per source
module, goes to ``<out>/<group>/summary.json`` and to stdout; ``<out>/<group>/survivors.txt`` lists the
surviving mutants (``mutmut show NAME`` in that directory prints one). ``--survivors`` copies the current
tests in and runs only the mutants that survived last time (mutmut collects coverage for new tests itself).

This is a developer tool, not a test: it is never collected by pytest and never part of ``make test``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
          37: "killed", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout", -11: "crashed", -9: "crashed",
          None: "not checked"}


def _toml_list(values: list[str]) -> str:
    return "[" + ", ".join(json.dumps(v) for v in values) + "]"


def _mutmut_section(settings: dict, group: dict) -> str:
    args = list(settings["pytest_args"]) + [f"--deselect={d}" for d in group.get("deselect", [])]
    return "\n".join([
        "[tool.mutmut]",
        'source_paths = ["src"]',
        f"only_mutate = {_toml_list(group['mutate'])}",
        f"pytest_add_cli_args = {_toml_list(args)}",
        f"pytest_add_cli_args_test_selection = {_toml_list(group['tests'])}",
        "do_not_mutate_patterns = [" + ", ".join("'" + p + "'" for p in settings["do_not_mutate_patterns"]) + "]",
        f"timeout_multiplier = {float(settings['timeout_multiplier'])}",
        f"timeout_constant = {float(settings['timeout_constant'])}",
        "use_git_change_detection = false",
        "",
    ])


def _refresh_unmutated(group: dict, work: Path) -> None:
    """Bring the copies of the modules a group does not mutate in ``<work>/mutants`` up to date.

    mutmut copies such a module into ``mutants/`` only when it is absent there, so a resumed run would
    otherwise test the mutants against the other modules as they were at the first run. Mutated modules
    are left to mutmut (it regenerates a module whose source is newer than its mutants).
    """
    mutants = work / "mutants"
    if not mutants.exists():
        return
    mutated = {p.resolve() for pattern in group["mutate"] for p in work.glob(pattern)}
    for source in (work / "src").rglob("*.py"):
        if source.resolve() in mutated:
            continue
        target = mutants / source.relative_to(work)
        if not target.exists() or target.read_bytes() != source.read_bytes():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    for target in (mutants / "src").rglob("*.py"):
        if not (work / target.relative_to(mutants)).exists():
            target.unlink()


def prepare(group: dict, settings: dict, work: Path, fresh: bool) -> None:
    """Copy the repository into ``work`` and write the group's mutmut configuration."""
    if fresh and work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    for name in ("src", "tests"):
        target = work / name
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(ROOT / name, target, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    _refresh_unmutated(group, work)
    text = (ROOT / "pyproject.toml").read_text()
    text = re.sub(r"(?ms)^\[tool\.mutmut\].*?(?=^\[|\Z)", "", text)  # the group's section replaces any other
    (work / "pyproject.toml").write_text(text.rstrip() + "\n\n" + _mutmut_section(settings, group))


def run(group: dict, settings: dict, work: Path, names: list[str] | None = None) -> int:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    mutmut = Path(sys.executable).with_name("mutmut")
    cmd = ["nice", "-n", "19", str(mutmut), "run", "--max-children", str(settings["max_children"]), *(names or [])]
    with open(work / ("mutmut-survivors.log" if names else "mutmut.log"), "w") as log:
        return subprocess.call(cmd, cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)


def summarise(group: dict, work: Path) -> dict:
    """Counts per source module from mutmut's ``.meta`` files."""
    modules: dict[str, dict[str, int]] = {}
    survivors: list[str] = []
    for meta in sorted((work / "mutants" / "src").rglob("*.py.meta")):
        data = json.loads(meta.read_text())
        module = str(meta.relative_to(work / "mutants"))[: -len(".meta")]
        counts = modules.setdefault(module, {})
        for key, code in data["exit_code_by_key"].items():
            status = STATUS.get(code, "suspicious")
            counts[status] = counts.get(status, 0) + 1
            if status in ("survived", "no tests"):  # "no tests": no selected test calls the mutated function
                survivors.append(key)
    for counts in modules.values():
        counts["mutants"] = sum(counts.values())
        checked = counts.get("killed", 0) + counts.get("survived", 0) + counts.get("timeout", 0)
        counts["kill_rate_raw"] = round((counts.get("killed", 0) + counts.get("timeout", 0)) / checked, 4) \
            if checked else None
    (work / "survivors.txt").write_text("\n".join(survivors) + ("\n" if survivors else ""))
    summary = {"group": group["name"], "tests": group["tests"], "modules": modules}
    (work / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("groups", nargs="*", help="group names from mutation.toml (default: all, in order)")
    parser.add_argument("--out", default=str(ROOT / "out" / "mutation"))
    parser.add_argument("--fresh", action="store_true", help="discard earlier results of these groups")
    parser.add_argument("--survivors", action="store_true", help="rerun only the last run's survivors")
    parser.add_argument("--summary-only", action="store_true", help="only summarise earlier results")
    ns = parser.parse_args(argv)
    config = tomllib.loads((ROOT / "mutation.toml").read_text())
    settings, groups = config["settings"], {g["name"]: g for g in config["group"]}
    unknown = [g for g in ns.groups if g not in groups]
    if unknown:
        parser.error(f"unknown group(s) {unknown}; mutation.toml has {list(groups)}")
    status = 0
    for name in ns.groups or list(groups):
        group, work = groups[name], Path(ns.out) / name
        if not ns.summary_only:
            names = None
            if ns.survivors:
                names = (work / "survivors.txt").read_text().split() if (work / "survivors.txt").exists() else []
                if not names:
                    print(f"[{name}] no survivors recorded", flush=True)
                    continue
            prepare(group, settings, work, ns.fresh and not ns.survivors)
            start = time.monotonic()
            code = run(group, settings, work, names)
            print(f"[{name}] mutmut exit code {code} after {time.monotonic() - start:.0f} s "
                  f"(log: {work / 'mutmut.log'})", flush=True)
            status = status or code
        summary = summarise(group, work)
        for module, counts in summary["modules"].items():
            print(f"[{name}] {module}: {json.dumps(counts)}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
