#!/usr/bin/env python3
"""Every repository path that the code and the docs cite exists (run by .ci/run).

Scans the repository's code and docs (*.rs, *.md, *.py, *.sh, *.toml, *.yml, *.yaml, *.slurm and
.ci/run, tracked or not yet added, ignored files excepted) for

* cited paths: tokens that begin with a top-level directory of the repository
  (`docs/precision.md`, `server/data/theories.csv`, `server/src/lib.rs`,
  `../../tests/data/erfc-oracle.csv` in an include_str!, `"/../tests/data/erfc-oracle.csv"`
  after CARGO_MANIFEST_DIR)
  and either end in a known file extension or a `/` (a folder), or name a folder of results/
  or .ci/, or are at least three segments deep;
* bare document names (`precision.md`; in code only when quoted): some file of the repository
  must have that name;
* relative Markdown link targets (`[text](model.md)`), resolved from the linking file;
* citations of the notes beside the repository (`..` followed by `/shared/`), which readers
  of the repository do not have: cite docs/ or the primary source instead.

A cited path exists if it names a file or a folder of the working tree, taken from the
repository root, from the citing file's crate (the nearest folder above it with a Cargo.toml:
include_str!, CARGO_MANIFEST_DIR and the tests' working directory) or from the citing file's
folder. Not citations, so skipped: anything inside a URL, glob and template patterns (a token
followed by `*`, `{`, `<` or `$`), paths built at run time (`$OUT/...`, `DIR/...`), absolute
paths (`/tmp/...`), paths inside another name (`csm-results/...`, `target/...` is not a
top-level folder of the repository), and paths in another repository, which are written with
that repository in front (`owner/name/path`, `name:path`) or as a URL.

Prints "citations: N cited paths, all present" and exits 0, or lists file:line: path for every
missing one and exits 1. Python 3 standard library only.
"""

import os
import re
import subprocess
import sys

SCANNED_SUFFIXES = (".rs", ".md", ".py", ".sh", ".toml", ".yml", ".yaml", ".slurm")
SCANNED_NAMES = {".ci/run"}
EXTENSIONS = {
    "rs", "md", "py", "sh", "toml", "yml", "yaml", "slurm", "lock", "csv", "json", "txt", "svg",
    "png", "sql", "bin", "html", "js", "css", "cpp", "c", "h", "tsv", "dat", "log", "sqlite",
}
URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*://\S+")
# The notes beside the repository: built so that this file does not cite them itself.
OUTSIDE = re.compile(r"(?<![\w.])\.\.(/\.\.)*/" + "shared" + r"(/|\b)")
MD_NAME = re.compile(r"(?<![\w./:-])([\w-]+\.md)\b")
# In code a bare name counts only quoted (`precision.md`, "precision.md"); unquoted it may be a
# field access (a variable, a dot, a field named md).
MD_NAME_QUOTED = re.compile(r"(?<=[`\"'])([\w-]+\.md)(?=[`\"'#])")
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")


def git_files(root):
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root, check=True, capture_output=True,
    ).stdout.decode()
    # A deleted file that is still in the index is not in the working tree.
    return sorted(p for p in set(out.split("\0")) if p and os.path.isfile(os.path.join(root, p)))


def path_pattern(top_dirs):
    tops = "|".join(re.escape(d) for d in sorted(top_dirs, key=len, reverse=True))
    # Not after a word character, '.', '/', '$', '-' or ':' (another name, an absolute or
    # run-time path, another repository), except for a string that starts with "/" (a path
    # appended to CARGO_MANIFEST_DIR) or with ../ segments (relative to the citing file).
    return re.compile(
        r'(?:(?<="/)|(?<![\w./$:-]))((?:\.\./)*)((?:' + tops + r')/[A-Za-z0-9_./-]*)'
    )


def is_citation(path, next_char):
    if next_char and next_char in "*{<$[%":
        return False  # a pattern or a path completed at run time
    if "//" in path or "/./" in path or path.endswith("/."):
        return False
    if path.endswith("/"):
        return True
    segments = path.split("/")
    last = segments[-1]
    if "." in last:
        return last.rsplit(".", 1)[1] in EXTENSIONS
    return segments[0] in ("results", ".ci") or len(segments) >= 3


def crate_dir(rel, crates):
    d = os.path.dirname(rel)
    while d:
        if d in crates:
            return d
        d = os.path.dirname(d)
    return ""


def resolves(root, bases, prefix, path, entries):
    for base in bases:
        joined = os.path.normpath(os.path.join(base, prefix + path)) if base else None
        if joined is None or joined.startswith(".."):
            joined = os.path.normpath(path)  # from the root, the ../ dropped
        if joined.rstrip("/") in entries:
            return True
    return False


def main():
    root = subprocess.run(
        ["git", "rev-parse", "--show-toplevel"], check=True, capture_output=True, text=True
    ).stdout.strip()
    files = git_files(root)
    entries = set(files)
    for f in files:
        d = os.path.dirname(f)
        while d:
            entries.add(d)
            d = os.path.dirname(d)
    names = {os.path.basename(f) for f in files}
    crates = {os.path.dirname(f) for f in files if os.path.basename(f) == "Cargo.toml"}
    top_dirs = {f.split("/", 1)[0] for f in files if "/" in f}
    pattern = path_pattern(top_dirs)
    this = os.path.relpath(os.path.abspath(__file__), root)

    cited = set()
    missing = {}  # (file, line, path) -> note
    for rel in files:
        if not (rel.endswith(SCANNED_SUFFIXES) or rel in SCANNED_NAMES):
            continue
        try:
            with open(os.path.join(root, rel), encoding="utf-8") as fh:
                lines = fh.read().splitlines()
        except UnicodeDecodeError:
            continue
        bases = ["", crate_dir(rel, crates), os.path.dirname(rel)]
        markdown = rel.endswith(".md")
        fenced = False
        for number, line in enumerate(lines, 1):
            if markdown and line.lstrip().startswith("```"):
                fenced = not fenced
            text = URL.sub(" ", line)
            outside = None if rel == this else OUTSIDE.search(text)
            if outside:
                missing[(rel, number, outside.group(0))] = "  (outside the repository)"
            for m in pattern.finditer(text):
                prefix, path = m.group(1), m.group(2).rstrip(".,;:")
                next_char = text[m.end():m.end() + 1]
                if not is_citation(path, next_char) or OUTSIDE.match(prefix + path):
                    continue
                cited.add(path)
                if not resolves(root, bases, prefix, path, entries):
                    missing.setdefault((rel, number, prefix + path), "")
            for m in (MD_NAME if markdown and not fenced else MD_NAME_QUOTED).finditer(text):
                cited.add(m.group(1))
                if m.group(1) not in names:
                    missing.setdefault((rel, number, m.group(1)), "")
            if markdown and not fenced:
                for m in MD_LINK.finditer(text):
                    target = m.group(1).split("#", 1)[0]
                    if not target or ":" in target or target.startswith("/"):
                        continue
                    cited.add(os.path.normpath(os.path.join(os.path.dirname(rel), target)))
                    if not resolves(root, [os.path.dirname(rel)], "", target, entries):
                        missing.setdefault((rel, number, target), "  (link)")

    if missing:
        for (rel, number, path), note in sorted(missing.items()):
            print(f"{rel}:{number}: {path}{note}")
        sys.stdout.flush()
        print(
            f"citations: {len(missing)} of the cited paths above are not in the repository "
            "(cite a file of the repository or the primary source)",
            file=sys.stderr,
        )
        return 1
    print(f"citations: {len(cited)} cited paths, all present")
    return 0


if __name__ == "__main__":
    sys.exit(main())
