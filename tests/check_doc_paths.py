"""Fails when a Markdown file of the repository sends the reader outside the repository.

Usage: check_doc_paths.py REPOSITORY_ROOT

The files: every *.md under the root that git tracks or would track (git ls-files, so build/, out/
and other ignored folders are left out); when the root is not a git checkout of its own (a scratch
copy), every *.md outside .git, build/ and out/.

The rules, for each file (the line of each finding is printed):
1. Links. The target of a Markdown link or image, [text](target), ![alt](target), of a reference
   definition [label]: target, and of an HTML href="target" or src="target", unless it is a URL
   (scheme:...) or an anchor (#...):
   * an absolute path (/...) or a home path (~...) is an error: it names the machine, not the
     repository;
   * a relative path must resolve, from the file's folder, to a file or folder that exists inside
     the repository (so a link that climbs out, ../../x, and a broken link are both errors).
2. Paths in the text (prose and code alike):
   * a path that climbs, ../x, must resolve from the file's folder to something that exists inside
     the repository (the repository writes its own paths from the root, scenes/punch.toml, so a
     ../ that does not land on one of its files points at a sibling checkout);
   * an absolute path under a machine's work or home folders (/work/, /home/, /root/, /Users/) or
     a home path (~/) is an error anywhere.
   System paths used in commands and examples (/usr/bin/python3, /proc/loadavg, /tmp/build) are
   allowed in the text: they name the tool or a scratch folder, not a document to read. They are
   still errors as link targets (rule 1)."""
import os
import re
import subprocess
import sys
import urllib.parse

root = os.path.realpath(sys.argv[1])

LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]\n]+\]:\s*<?(\S+?)>?(?:\s|$)")
HTML = re.compile(r"""\b(?:href|src)\s*=\s*["']([^"']+)["']""")
CLIMB = re.compile(r"(?<![\w./~-])(\.\./[\w./@+-]*)")
MACHINE = re.compile(r"(?<![\w./~-])((?:/work|/home|/root|/Users)/[\w./@+-]*|~/[\w./@+-]*)")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def markdown_files():
    try:
        top = subprocess.run(["git", "-C", root, "rev-parse", "--show-toplevel"], check=True,
                             capture_output=True).stdout.decode().strip()
        if os.path.realpath(top) != root:
            raise OSError("the root is a copy inside another checkout, not a checkout itself")
        out = subprocess.run(["git", "-C", root, "ls-files", "-z", "--cached", "--others", "--exclude-standard",
                              "--", "*.md"], check=True, capture_output=True).stdout
        return sorted({f for f in out.decode().split("\0") if f and os.path.isfile(os.path.join(root, f))})
    except (OSError, subprocess.CalledProcessError):
        found = []
        for here, dirs, files in os.walk(root):
            rel = os.path.relpath(here, root)
            dirs[:] = [d for d in dirs if not (rel == "." and d in (".git", "build", "out"))]
            found += [os.path.normpath(os.path.join(rel, f)) for f in files if f.endswith(".md")]
        return sorted(found)


def inside(path):
    return path == root or path.startswith(root + os.sep)


def resolves_inside(folder, target):
    """True when target, relative to folder, names an existing file or folder inside the root."""
    path = os.path.realpath(os.path.join(folder, urllib.parse.unquote(target)))
    return inside(path) and os.path.exists(path)


def check(rel):
    problems = []
    folder = os.path.dirname(os.path.join(root, rel))
    with open(os.path.join(root, rel), encoding="utf-8") as f:
        lines = f.read().split("\n")
    for number, line in enumerate(lines, 1):
        targets = LINK.findall(line) + HTML.findall(line)
        m = REFDEF.match(line)
        if m:
            targets.append(m.group(1))
        for target in targets:
            if SCHEME.match(target) or target.startswith("#"):
                continue
            path = target.split("#", 1)[0].split("?", 1)[0]
            if not path:
                continue
            if path.startswith("/") or path.startswith("~"):
                problems.append((number, f"link to an absolute path: {target}"))
            elif not resolves_inside(folder, path):
                problems.append((number, f"link that does not resolve to a file of the repository: {target}"))
        for path in CLIMB.findall(line):
            if path in targets:
                continue  # a link target, checked above
            if not resolves_inside(folder, path.rstrip(".")):
                problems.append((number, f"relative path outside the repository: {path}"))
        for path in MACHINE.findall(line):
            problems.append((number, f"path on this machine, outside the repository: {path}"))
    return problems


files = markdown_files()
bad = 0
for rel in files:
    for number, what in check(rel):
        print(f"{rel}:{number}: {what}")
        bad += 1
if not files:
    print(f"no Markdown files found under {root}")
    sys.exit(1)
print(f"{len(files)} Markdown files, {bad} reference(s) outside the repository")
sys.exit(1 if bad else 0)
