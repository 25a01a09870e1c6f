#!/usr/bin/env python3
"""Writes every ```cpp, ```c and ```python block of the given Markdown files to OUT_DIR as its own
file, and OUT_DIR/snippets.txt with one line per block: file|language|has_main|source:line|mpi,
mpi 1 for a block that includes the MPI part (ulsph/comm/..., ulsph/ulsph_mpi.h): it is built only
against a package with MPI, and run under the MPI launcher.

Also writes OUT_DIR/unity.cpp: every C++ block but the MPI ones in one translation unit (each in a namespace of its
own, after the union of their #include lines; `unity NAME ARGS...` runs NAME's main), which
compiles in a fraction of the time of one translation unit per block.

    extract_snippets.py OUT_DIR DOC.md...
"""
import re
import sys
from pathlib import Path

SUFFIX = {"cpp": "cpp", "c": "c", "python": "py"}


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    manifest = []
    for doc in map(Path, sys.argv[2:]):
        lines = doc.read_text().splitlines()
        k = 0
        while k < len(lines):
            m = re.fullmatch(r"```(cpp|c|python)\s*", lines[k])
            if not m:
                k += 1
                continue
            start = k + 1
            end = start
            while end < len(lines) and lines[end].strip() != "```":
                end += 1
            if end == len(lines):
                sys.exit(f"{doc}:{k + 1}: unterminated ``` block")
            lang, body = m.group(1), "\n".join(lines[start:end]) + "\n"
            name = f"{doc.stem.lower()}_{start + 1}.{SUFFIX[lang]}"
            (out / name).write_text(f"// {doc.name}:{start + 1}\n" if lang != "python" else f"# {doc.name}:{start + 1}\n")
            with open(out / name, "a") as f:
                f.write(body)
            has_main = lang != "python" and re.search(r"\bint main\s*\(", body) is not None
            mpi = re.search(r'^#include [<"]ulsph/(comm/|ulsph_mpi\.h)', body, re.M) is not None
            manifest.append(f"{name}|{lang}|{int(has_main)}|{doc.name}:{start + 1}|{int(mpi)}")
            k = end + 1
    (out / "snippets.txt").write_text("\n".join(manifest) + "\n")
    write_unity(out, [m.split("|") for m in manifest])
    print(f"{len(manifest)} snippets from {len(sys.argv) - 2} files")


def write_unity(out, entries):
    includes, blocks, calls = [], [], []
    for name, lang, has_main, where, mpi in entries:
        if lang != "cpp" or mpi == "1":  # the MPI blocks are their own programs
            continue
        ns = "snippet_" + name.split(".")[0]
        lines = (out / name).read_text().splitlines()[1:]
        body = []
        for line in lines:
            if line.startswith("#include"):
                if line not in includes:
                    includes.append(line)
                body.append("")  # keeps the line numbers of #line
            else:
                body.append(line)
        doc, line = where.split(":")
        blocks.append(f"namespace {ns} {{\n#line {line} \"{doc}\"\n" + "\n".join(body) + "\n}\n")
        if has_main == "1":
            calls.append(f'    if (which == "{name.split(".")[0]}") return call(&{ns}::main, argc - 1, argv + 1);')
    text = "// Every C++ block of the documentation in one translation unit (tests/installed).\n"
    text += "\n".join(includes) + "\n#include <string>\n#include <type_traits>\n\n" + "\n".join(blocks)
    text += """
template <class Main>
int call(Main main, int argc, char** argv) {
    if constexpr (std::is_invocable_v<Main, int, char**>) return main(argc, argv);
    else return main();
}

int main(int argc, char** argv) {
    const std::string which = argc > 1 ? argv[1] : "";
""" + "\n".join(calls) + """
    return 2;
}
"""
    (out / "unity.cpp").write_text(text)


if __name__ == "__main__":
    main()
