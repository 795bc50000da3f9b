"""scripts/setup.sh's bookworm-backports line reuses the archive the apt sources already name
(one-line and deb822 formats), names no mirror of its own, and says what to add when no source
can be read. The sources are fake /etc/apt trees (LEAGUE_APT_ETC); nothing is installed."""

from __future__ import annotations

import os
import re
import subprocess

import pytest

from tests.scripts.conftest import ROOT

SCRIPT = ROOT / "scripts" / "setup.sh"
ARCHIVE = "http://apt.example.invalid/debian"  # a placeholder, never contacted


def backports_line(etc) -> subprocess.CompletedProcess:
    env = {**os.environ, "LEAGUE_APT_ETC": str(etc)}
    return subprocess.run(
        ["bash", str(SCRIPT), "--backports-line"],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
    )


def apt_tree(tmp_path, sources_list: str | None = None, **parts: str):
    etc = tmp_path / "apt"
    (etc / "sources.list.d").mkdir(parents=True)
    if sources_list is not None:
        (etc / "sources.list").write_text(sources_list)
    for name, text in parts.items():
        (etc / "sources.list.d" / name.replace("_", ".")).write_text(text)
    return etc


DEB822 = f"""Types: deb
# a comment line
URIs: {ARCHIVE}
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://security.example.invalid/debian-security
Suites: bookworm-security
Components: main
"""


@pytest.mark.parametrize(
    ("sources_list", "parts"),
    [
        (f"deb {ARCHIVE} bookworm main contrib\n", {}),
        (f"# deb http://old.example.invalid/x bookworm main\ndeb {ARCHIVE}/ bookworm main\n", {}),
        (f"deb [arch=amd64 signed-by=/usr/share/keyrings/k.gpg] {ARCHIVE} bookworm main\n", {}),
        (None, {"debian_sources": DEB822}),
        (  # security first, then a third-party suite, then the archive (in sources.list.d)
            "deb http://security.example.invalid/debian-security bookworm-security main\n",
            {
                "other_list": "deb https://vendor.example.invalid/apt stable main\n",
                "debian_sources": DEB822,
            },
        ),
        (None, {"updates_list": f"deb {ARCHIVE} bookworm-updates main\n"}),
    ],
    ids=["one-line", "trailing-slash", "options", "deb822", "skips-others", "updates-only"],
)
def test_backports_reuse_the_archive_already_named(tmp_path, sources_list, parts):
    res = backports_line(apt_tree(tmp_path, sources_list, **parts))
    assert res.returncode == 0, res.stderr
    assert res.stdout == f"deb {ARCHIVE} bookworm-backports main\n"


def test_disabled_deb822_stanza_is_not_reused(tmp_path):
    disabled = DEB822.replace("Types: deb\n# a comment", "Types: deb\nEnabled: no\n# a comment")
    res = backports_line(apt_tree(tmp_path, None, debian_sources=disabled))
    assert res.returncode == 1 and res.stdout == ""


@pytest.mark.parametrize("case", ["nothing", "unreadable", "only-security"])
def test_no_readable_archive_says_what_to_add(tmp_path, case):
    if case == "nothing":
        etc = apt_tree(tmp_path)
    elif case == "only-security":
        etc = apt_tree(tmp_path, "deb http://security.example.invalid/ds bookworm-security main\n")
    else:
        etc = tmp_path / "missing"  # no /etc/apt at all
    res = backports_line(etc)
    assert res.returncode == 1 and res.stdout == ""
    assert "deb <your Debian mirror URI> bookworm-backports main" in res.stderr
    assert f"{etc}/sources.list.d/bookworm-backports.list" in res.stderr


def test_the_script_names_no_mirror_host():
    text = SCRIPT.read_text()
    urls = re.findall(r"[a-z]+://[^\s'\"]+", text)
    assert urls == [], urls
