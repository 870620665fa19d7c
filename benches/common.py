"""What the benchmark scripts share: their flags, the example files and
one render's stats. The scripts run from the repository's root."""
import json
import os
import subprocess


def parse(argv, runs=3, size="640x480", options=()):
    """`--runs N`, `--size WxH` and each flag of `options` (one value each,
    e.g. "--vs"); the other arguments are files. Returns the settings (by
    name, without dashes) and the files."""
    got = {"runs": runs, "size": size, **{o.lstrip("-"): None for o in options}}
    files, args = [], list(argv)
    while args:
        a = args.pop(0)
        if a == "--runs":
            got["runs"] = int(args.pop(0))
        elif a == "--size":
            got["size"] = args.pop(0)
        elif a in options:
            got[a.lstrip("-")] = args.pop(0)
        else:
            files.append(a)
    return got, files


def examples():
    """Every example file, in order."""
    return sorted(f"examples/{f}" for f in os.listdir("examples") if f.endswith(".imp"))


def render_stats(binary, path, size, flags, tmp):
    """The stats of `binary render path --size size` with `flags`, in the
    scratch directory `tmp`."""
    out = os.path.join(tmp, "s.json")
    subprocess.run([binary, "render", path, "--size", size, "-o", os.path.join(tmp, "x.png"), "--stats", out]
                   + list(flags), check=True, stderr=subprocess.DEVNULL)
    with open(out) as f:
        return json.load(f)
