#!/usr/bin/env python3
"""The include rules the build's include roots cannot see (docs/architecture.md):

- within sim/, the subsystems build on each other in one order:
  env <- eval <- train <- experiments <- distributed; an include against it is reported;
- no two concepts (file pairs, x.h + x.cpp) of the library include each other.

Usage: check_includes.py SOURCE_DIR. Exit status 1, naming each offending include, on a
violation."""
import collections
import os
import re
import sys

LAYERS = ["core", "graph", "nn", "sim", "app"]
SIM_ORDER = ["env", "eval", "train", "experiments", "distributed"]
INCLUDE = re.compile(r'^\s*#\s*include\s+"cvgnn/([^"]+)"', re.M)


def concept(path):
    return os.path.splitext(path)[0]


def main(root):
    includes = collections.defaultdict(set)  # concept -> {(included concept, file)}
    for layer in LAYERS:
        for folder, _, files in os.walk(os.path.join(root, layer)):
            for name in files:
                if not name.endswith((".h", ".cpp")):
                    continue
                path = os.path.relpath(os.path.join(folder, name), root)
                with open(os.path.join(root, path), encoding="utf-8") as f:
                    for target in INCLUDE.findall(f.read()):
                        if concept(target) != concept(path):
                            includes[concept(path)].add((concept(target), path))
    problems = []
    for source, targets in includes.items():
        for target, path in targets:
            if any(t == source for t, _ in includes.get(target, ())):
                if source < target:
                    problems.append(f"{source} and {target} include each other ({path})")
            s, t = source.split("/"), target.split("/")
            if s[0] == "sim" == t[0] and len(s) == 3 and len(t) == 3:
                if s[1] in SIM_ORDER and t[1] in SIM_ORDER and \
                        SIM_ORDER.index(t[1]) > SIM_ORDER.index(s[1]):
                    problems.append(f"{path} includes {target}.h: sim/{s[1]} may not use "
                                    f"sim/{t[1]} (order: {' <- '.join(SIM_ORDER)})")
    for p in sorted(problems):
        print(p)
    if not includes:
        print(f"no sources found under {root}")
        return 1
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
