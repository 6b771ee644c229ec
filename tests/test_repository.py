"""The repository as a reader meets it: no tracked file names a path of the development machine
or dates a figure by a numbered work period instead of a calendar date and a commit, and the
README stays a front door. Pure file scanning over `git ls-files`: no JAX, well under a second."""
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# An absolute path of the development machine: one of these roots at the start of a word (not
# inside a longer path or a URL: a results folder named tmp, or a URL's home page, pass).
ABSOLUTE_PATH = re.compile(r"(?<![\w.~/-])/(?:work|root|tmp|home|opt|Users)/")
# A figure dated by a numbered work period: the word, singular or plural, then its number (11,
# 12-13, 6/7).
WORK_PERIOD = re.compile(r"\bsessions?[\s-]+\d", re.IGNORECASE)
README_MAX_LINES = 220


def _tracked_text_files() -> dict[str, str]:
    """Path -> text of every tracked file that is text (binaries skipped), but .gitignore, which
    names the machine's folders it keeps out. This test is scanned too: its examples are built
    from parts."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    texts = {}
    for path in out.decode().split("\0"):
        if not path or os.path.basename(path) == ".gitignore":
            continue
        full = os.path.join(ROOT, path)
        if not os.path.isfile(full):  # deleted in the work tree, not yet committed
            continue
        with open(full, "rb") as f:
            data = f.read()
        if b"\0" in data[:8192]:
            continue
        try:
            texts[path] = data.decode("utf-8")
        except UnicodeDecodeError:
            continue
    assert texts, "git ls-files found no text file"
    return texts


def _hits(pattern: re.Pattern, texts: dict[str, str]) -> list[str]:
    hits = []
    for path, text in sorted(texts.items()):
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            start = text.rfind("\n", 0, m.start()) + 1
            end = text.find("\n", m.end())
            snippet = text[start:end if end >= 0 else len(text)].strip()
            hits.append(f"{path}:{line}: {snippet[:160]}")
    return hits


def test_no_tracked_file_names_an_absolute_path_of_the_development_machine():
    hits = _hits(ABSOLUTE_PATH, _tracked_text_files())
    assert not hits, ("absolute paths of the development machine (write them relative to the repository, "
                      "or as RUNS/... / CHECKOUT/...):\n" + "\n".join(hits))


def test_no_tracked_file_dates_a_figure_by_a_work_period():
    hits = _hits(WORK_PERIOD, _tracked_text_files())
    assert not hits, ("figures dated by a numbered work period (date them by calendar date and commit, "
                      "e.g. '2026-12-14, a31e37b'):\n" + "\n".join(hits))


def test_the_readme_stays_a_front_door():
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        lines = f.read().splitlines()
    assert len(lines) <= README_MAX_LINES, (
        f"README.md has {len(lines)} lines (at most {README_MAX_LINES}); move the depth to docs/")


# The examples are built from parts (P for the leading slash, PERIOD for the word), so that this
# file, which a reader also sees, names no path of the machine and dates nothing by a work period.
P, PERIOD = "/", "session"


@pytest.mark.parametrize("text, expected", [
    (f"see {P}work/persist/runs/v1", True), (f"({P}tmp/wt9)", True), (f"`{P}home/u/x`", True),
    (f"{P}Users/me/", True), (f"results{P}tmp/x", False), (f"https://example.org{P}home/page", False),
    (f".{P}opt/x", False), (f"~{P}work/x", False),
])
def test_the_path_pattern_finds_absolute_paths_only(text, expected):
    assert bool(ABSOLUTE_PATH.search(text)) is expected


@pytest.mark.parametrize("text, expected", [
    (f"in {PERIOD} 11", True), (f"{PERIOD.title()}s 12-13", True), (f"the {PERIOD}-6/7 runs", True),
    (f"{PERIOD}\n12", True),
    ("a pytest session, 2 devices", False), ("sessions", False), ("2026-12-14, a31e37b", False),
])
def test_the_work_period_pattern_finds_numbered_work_periods_only(text, expected):
    assert bool(WORK_PERIOD.search(text)) is expected



def test_the_tested_lowest_versions_are_the_floors_of_pyproject():
    """.ci/run installs .ci/lowest.txt and runs the fast tier: it must pin exactly the floors."""
    def version(v):
        parts = [int(x) for x in v.split(".")]
        while parts and parts[-1] == 0:
            parts.pop()
        return parts

    text = open(os.path.join(ROOT, "pyproject.toml")).read()
    deps = text[text.index("dependencies = ["):]
    floors = dict(re.findall(r'"([A-Za-z0-9_.-]+)>=([0-9.]+)"', deps[:deps.index("]")]))
    pins = dict(re.findall(r"^([A-Za-z0-9_.-]+)==([0-9.]+)$", open(os.path.join(ROOT, ".ci", "lowest.txt")).read(),
                           re.M))
    assert len(floors) == 8 and set(floors) <= set(pins), (floors, pins)
    for name, floor in floors.items():
        assert version(pins[name]) == version(floor), (name, floor, pins[name])
    assert pins["jaxlib"] == pins["jax"]
