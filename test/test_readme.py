"""The usage page's examples run as written: the blocks between readme-examples markers
of ``twomr_msgs_docs/usage.md`` (the README links there).

Each line is run in order with bash, as a user would from the repository's folder
(here a fresh folder whose ``config`` is the repository's, ``.venv/bin/`` this
environment's), on a DDS domain of the test's own; every line must exit 0 and leave
what the next one reads.
"""

import re
import shlex
import subprocess

import pytest

from ros_helpers import BIN, ROOT, next_domain, ros_env

pytestmark = [pytest.mark.dds, pytest.mark.slow]
USAGE = ROOT / "twomr_msgs_docs" / "usage.md"


def readme_blocks() -> list:
    """The command lines of each of usage.md's examples blocks (comments cut off)."""
    text = USAGE.read_text()
    blocks = re.findall(r"<!-- readme-examples: run -->\s*```sh\n(.*?)```", text, re.S)
    assert blocks, "twomr_msgs_docs/usage.md has no readme-examples block"
    return [[ln for ln in (line.split("  #")[0].strip() for line in b.splitlines()) if ln]
            for b in blocks]


def readme_examples() -> list:
    """Every example line, block after block."""
    return [line for block in readme_blocks() for line in block]


def test_the_examples_name_only_what_they_make_or_the_package_ships():
    made = set()
    for line in readme_examples():
        args = shlex.split(line.split(">")[0])
        outs = [args[i + 1] for i, a in enumerate(args[:-1]) if a in ("--record", "--out")]
        if ">" in line:
            outs.append(line.rsplit(">", 1)[1].strip())
        for a in args:
            if a.startswith("config/"):
                assert (ROOT / a).is_file(), f"{line!r}: {a} is not shipped"
            elif a.startswith("out/") and a not in outs:
                assert any(a == m or a.startswith(m + "/") for m in made), \
                    f"{line!r} reads {a}, which no earlier line makes"
        made.update(outs)


def _run_block(lines, cwd, env) -> list:
    """Run a block's lines in order; ``[(line, status, output)]`` of the first failure."""
    for line in lines:
        r = subprocess.run(["bash", "-c", line.replace(".venv/bin/", f"{BIN}/")],
                           cwd=cwd, env=env, capture_output=True, text=True,
                           timeout=600, stdin=subprocess.DEVNULL)
        if r.returncode != 0:
            return [(line, r.returncode, r.stdout[-2000:] + r.stderr[-2000:])]
    return []


def test_the_readme_examples_run_as_written(tmp_path):
    """The blocks are independent of each other: they run side by side, each on a DDS
    domain of its own, each line of a block after the one before."""
    from concurrent.futures import ThreadPoolExecutor
    (tmp_path / "config").symlink_to(ROOT / "config")
    blocks = readme_blocks()
    # a domain per block: two blocks that bring a system up side by side on one domain
    # would each see the other as a foreign system and refuse (as bring-up should)
    envs = [dict(ros_env(next_domain()), TWOMR_FOREIGN_CHECK="0.5") for _ in blocks]
    with ThreadPoolExecutor(len(blocks)) as pool:
        failed = [f for res in pool.map(lambda b, e: _run_block(b, tmp_path, e), blocks, envs)
                  for f in res]
    assert not failed, failed
    for made in ("ex/tuned.yaml", "ex/cmp/report.md", "ol/report.md", "noisy/report.md"):
        assert (tmp_path / "out" / made).is_file(), made
