"""``microtransit gofs`` refuses bad input with one line and exit code 2, writing nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Refuse

CASES: dict[str, tuple[tuple[str, ...], str]] = {
    "timezone": (("--timezone", "Mars/Base"), "field '--timezone'"),
    "timezone-path": (("--timezone", "../../etc/passwd"), "field '--timezone'"),
    "start-date": (("--start-date", "2022-13-01"), "field '--start-date'"),
    "end-before-start": (("--start-date", "2022-09-01", "--end-date", "2022-08-01"),
                         "field '--end-date'"),
    "days": (("--days", "mon,someday"), "field '--days'"),
    "days-twice": (("--days", "mon,mon"), "field '--days'"),
    "base-url": (("--base-url", "ftp://example.org/"), "field '--base-url'"),
    "last-updated": (("--last-updated", "12"), "field '--last-updated'"),
    "zone": (("--zone", "atlantis"), "field '--zone'"),
    "spec-zone-without-calendar": (("--zone", "my.toml"), "my.toml"),
    "config-missing": (("--config", "nothere.toml"), "nothere.toml"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_gofs_options(refuse: Refuse, work: Path, case: str) -> None:
    args, says = CASES[case]
    refuse("gofs", "--out", "feed", *args, says=says)


def test_gofs_out_is_a_file_or_a_foreign_directory(refuse: Refuse, work: Path) -> None:
    (work / "f.json").write_text("{}")
    refuse("gofs", "--out", "f.json", says="field '--out'")
    (work / "mine").mkdir()
    (work / "mine" / "notes.txt").write_text("keep me")
    refuse("gofs", "--out", "mine", "--force", says="did not write")
