"""`toolreach report RUN_DIR`: one self-contained HTML page of a run, checked as a file and in a
real headless browser (Chromium through Selenium)."""

from __future__ import annotations

import base64
import json
import re
import shutil
import time
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from toolreach_env.benchmark.cli import main
from toolreach_env.benchmark.html_report import worst_trials, write_report
from toolreach_env.benchmark.rundir import TABLE_FILE, read_run
from toolreach_env.benchmark.video import FRAME_SIZE

REPO = Path(__file__).resolve().parent.parent
COMMITTED_RUN = REPO / "results" / "comparison" / "runs" / "random"
"""A committed full-protocol run whose code digests are of an older scheme."""
CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
TRIALS, STEPS, CONDITIONS = 4, 120, ("moving_tool", "moving_ball")
WORST = 2


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small oracle run: 2 conditions x 4 trials x 120 steps."""
    out = tmp_path_factory.mktemp("report") / "oracle-run"
    argv = ["evaluate", "--agent", "oracle", "--conditions", *CONDITIONS, "--trials", str(TRIALS)]
    argv += ["--steps", str(STEPS), "--workers", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def page(run_dir: Path) -> Path:
    """The report of the small run, its worst trials filmed (through the command)."""
    assert main(["report", str(run_dir), "--worst", str(WORST), "--no-progress"]) == 0
    return run_dir / "report.html"


class _Page(HTMLParser):
    """The parts of a page the tests read: every src/href, and the cells of each table row."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.links: list[str] = []
        self.rows: dict[str, list[list[str]]] = {}
        self._table: list[str] = []
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        self.links += [str(values[key]) for key in ("src", "href") if key in values]
        if tag == "table":
            self._table.append(values.get("id") or values.get("class") or "")
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table.pop()
        elif tag in ("td", "th") and self._row is not None and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.rows.setdefault(self._table[-1], []).append(self._row)
            self._row = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _media(text: str, mime: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(rf'src="data:{mime};base64,([A-Za-z0-9+/=]+)"', text)]


def test_the_page_is_one_file_that_needs_nothing_beside_it(page: Path) -> None:
    text = page.read_text()
    links = _Page(text).links
    assert links and all(link.startswith(("data:", "#")) for link in links), links
    assert "<script src" not in text and 'rel="stylesheet"' not in text
    (plot,) = _media(text, "image/png")
    assert plot.startswith(b"\x89PNG")
    films = _media(text, "video/mp4")
    assert len(films) == WORST and all(film[4:8] == b"ftyp" for film in films)
    assert [p.name for p in page.parent.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_the_trial_table_has_one_row_per_trial_of_the_run(page: Path, run_dir: Path) -> None:
    header, *rows = _Page(page.read_text()).rows["trials"]
    assert header[:3] == ["condition", "trial", "speed (px/step)"]
    records = read_run(run_dir).records
    assert sorted((row[0], int(row[1])) for row in rows) == sorted(
        (r["condition"], r["trial"]) for r in records
    )
    error = header.index("error (px)")
    by_trial = {(r["condition"], r["trial"]): r for r in records}
    for row in rows:
        assert float(row[error]) == pytest.approx(by_trial[row[0], int(row[1])]["error"], abs=0.05)


def test_the_summary_table_is_the_run_summary_with_its_intervals(page: Path, run_dir: Path) -> None:
    tables = _Page(page.read_text()).rows
    stored = (run_dir / TABLE_FILE).read_text()
    overall, by_speed = tables["summary"][1:], tables["summary-by-speed"][1:]
    assert [row[0] for row in overall] == list(CONDITIONS) and len(by_speed) == len(CONDITIONS) * TRIALS
    for row in overall + by_speed:
        assert "| " + " | ".join(row) + " |" in stored  # the cells of summary.md, intervals included


def test_the_worst_trials_are_filmed_and_replay_as_recorded(page: Path, run_dir: Path) -> None:
    text = page.read_text()
    for record in worst_trials(read_run(run_dir).records, WORST):
        anchor = f'id="film-{record["condition"]}-{record["trial"]}"'
        assert anchor in text
        figure = text[text.index(anchor) :].split("</figure>")[0]
        assert "(as recorded)" in figure


def test_worst_trials_are_failures_first_then_by_error() -> None:
    def record(condition: str, trial: int, success: bool, error: float) -> dict[str, Any]:
        return {"condition": condition, "trial": trial, "success": success, "error": error}

    records = [
        record("moving_ball", 0, True, 90.0),
        record("moving_tool", 1, False, 120.0),
        record("moving_tool", 2, False, 400.0),
        record("moving_tool", 3, True, 5.0),
        record("moving_ball", 4, False, 120.0),
    ]
    ranked = [(r["condition"], r["trial"]) for r in worst_trials(records, 4)]
    assert ranked == [("moving_tool", 2), ("moving_tool", 1), ("moving_ball", 4), ("moving_ball", 0)]


def test_a_committed_run_of_an_older_digest_scheme_gets_its_page(tmp_path: Path, capsys) -> None:
    out = tmp_path / "random.html"
    assert main(["report", str(COMMITTED_RUN), "--out", str(out), "--no-media"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    text = out.read_text()
    assert len(_Page(text).rows["trials"]) == 1 + 450
    assert _media(text, "video/mp4") == [] and "No films: not asked for (--no-media)" in text


def test_an_incomplete_run_gets_its_page_saying_so(tmp_path: Path, run_dir: Path) -> None:
    copy = tmp_path / "partial"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("report.html"))
    lines = (copy / "trials.jsonl").read_text().splitlines(keepends=True)
    (copy / "trials.jsonl").write_text("".join(lines[:-1]))
    result = write_report(copy, media=False, progress=False)
    text = result.path.read_text()
    expected = len(CONDITIONS) * TRIALS
    assert f"Incomplete run: {expected - 1} of {expected} trials" in text
    assert len(_Page(text).rows["trials"]) == expected  # the header and the trials kept


def test_a_run_whose_model_is_missing_gets_its_page_without_films(
    tmp_path: Path, run_dir: Path, capsys
) -> None:
    copy = tmp_path / "moved"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("report.html"))
    config = json.loads((copy / "config.json").read_text())
    config["agent_options"] = {"model": str(tmp_path / "gone.zip")}
    (copy / "config.json").write_text(json.dumps(config))
    assert main(["report", str(copy), "--no-progress"]) == 0
    assert "toolreach report: no films: the agent's model" in capsys.readouterr().err
    text = (copy / "report.html").read_text()
    assert (
        _media(text, "video/mp4") == []
        and f"No films: the agent&#x27;s model {tmp_path / 'gone.zip'}" in text
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["{tmp}"], "{tmp} is not a run directory (no config.json)"),
        (["{tmp}/missing"], "{tmp}/missing is not a run directory (no config.json)"),
        (
            ["{run}", "--out", "{tmp}/page.txt"],
            "--out '{tmp}/page.txt': expected a file ending in .html or .htm",
        ),
        (["{run}", "--worst", "-1"], "--worst: expected an integer >= 0, got '-1'"),
    ],
)
def test_bad_input_is_one_clear_error_line(
    tmp_path: Path, run_dir: Path, capsys, args: list[str], message: str
) -> None:
    def fill(text: str) -> str:
        return text.format(tmp=tmp_path, run=run_dir)

    try:
        code = main(["report", *map(fill, args)])
    except SystemExit as exc:  # what argparse does with a bad option value
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("toolreach: error:") and fill(message) in err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Chromium driven by Selenium, its console log kept."""
    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip(
            "needs chromium and chromedriver on PATH (Debian: apt-get install chromium chromium-driver)"
        )
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(flag)
    options.add_argument("--autoplay-policy=no-user-gesture-required")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_window_size(1400, 1000)
    try:
        yield driver
    finally:
        driver.quit()


def _wait_for(condition: Any, timeout: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(0.2)


def _column(browser: Any, header: str) -> list[str]:
    return list(
        browser.execute_script(
            "const heads = Array.from(document.querySelectorAll('#trials thead th'));"
            "const i = heads.findIndex((h) => h.textContent.replace(/[\\u25B2\\u25BC ]+$/, '') === arguments[0]);"
            "return Array.from(document.querySelectorAll('#trials tbody tr')).map("
            "(r) => r.cells[i].dataset.v ?? r.cells[i].textContent);",
            header,
        )
    )


def test_in_a_browser_the_page_loads_without_console_errors(browser: Any, page: Path) -> None:
    browser.get(page.as_uri())
    assert _wait_for(lambda: browser.execute_script("return document.readyState") == "complete")
    errors = [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]
    assert errors == []
    assert browser.execute_script("return document.querySelector('img.plot').naturalWidth") > 0


def test_in_a_browser_a_click_on_a_header_sorts_the_trial_table(browser: Any, page: Path) -> None:
    from selenium.webdriver.common.by import By

    browser.get(page.as_uri())
    heads = {h.text.strip(): h for h in browser.find_elements(By.CSS_SELECTOR, "#trials thead th")}
    before = [float(v) for v in _column(browser, "error (px)")]
    heads["error (px)"].click()
    ascending = [float(v) for v in _column(browser, "error (px)")]
    assert ascending == sorted(before) and ascending != before
    heads["error (px)"].click()
    assert [float(v) for v in _column(browser, "error (px)")] == sorted(before, reverse=True)
    heads["condition"].click()
    assert _column(browser, "condition") == sorted(_column(browser, "condition"))
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []


def test_in_a_browser_the_films_play(browser: Any, page: Path) -> None:
    browser.get(page.as_uri())
    count = browser.execute_script("return document.querySelectorAll('video').length")
    assert count == WORST
    for index in range(count):
        script = f"const v = document.querySelectorAll('video')[{index}];"
        browser.execute_script(script + "v.play();")
        state = _wait_for(
            lambda script=script: browser.execute_script(
                script
                + "return v.readyState >= 2 && v.currentTime > 0 ? [v.readyState, v.currentTime] : null;"
            )
        )
        assert state, browser.execute_script(
            script + "return [v.readyState, v.currentTime, v.error && v.error.code];"
        )
        assert browser.execute_script(script + "return v.videoWidth;") == FRAME_SIZE
