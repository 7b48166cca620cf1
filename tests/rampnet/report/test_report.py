"""``rampnet report`` of a real comparison and a real distributed run: verdict, ramps, tables,
figures, launch sections, settings, versions; rendered in Chromium too."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rampnet.cli.main import main
from rampnet.common.errors import ConfigError
from rampnet.plots import CAPTIONS
from rampnet.report.figures import DIAGNOSIS_FIGURE, DIAGNOSIS_HEADING
from rampnet.report.page import write_report
from rampnet.results import study_figures as study
from rampnet.results.frames import STATION_COLUMNS
from rampnet.results.tables import paired_ci
from tests.browsers import chromium
from tests.markdown import has_row, markdown_rows, markdown_tables

PLOTS = [f"figures/{name}" for name in CAPTIONS]
#: The queue estimate against the truth: in every report of a scenario with queue loops (single).
QUEUE_FIGURE = "figures/queue_estimate.png"
OCC = "Average deviation from the desired occupancy |occ − ô| per station (%)"
GAIN = "Average flow gain over no control per station (veh/h)"
GREEN = "Average green share per meter (%)"
TOTALS = "Network totals over the analysis window"


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real short comparison on corridor:2 with its report written by the command line."""
    out = tmp_path_factory.mktemp("report")
    code = main([
        "compare", "--scenario", "corridor:2", "--controllers", "none,fixed:600",
        "--seeds", "1,2", "--duration", "360", "--burn-in", "120", "--jobs", "1",
        "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert code == 0
    assert main(["report", str(out)]) == 0
    return out


class _Tables(HTMLParser):
    """Each ``<table>`` of a page as rows of cell texts, keyed by the ``<h2>`` above it."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.study_cells: dict[str, int] = {}
        self._heading: str | None = None
        self._text: list[str] | None = None
        self._rows: list[list[str]] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("h2", "th", "td"):
            self._text = []
        if tag == "h2":
            self._heading = ""
        elif tag == "table":
            self._rows = []
        elif tag == "tr" and self._rows is not None:
            self._rows.append([])
        if tag in ("th", "td") and ("class", "study") in attrs and self._heading:
            self.study_cells[self._heading] = self.study_cells.get(self._heading, 0) + 1

    def handle_data(self, data: str) -> None:
        if self._text is not None:
            self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "h2" and self._text is not None:
            self._heading = "".join(self._text)
        elif tag in ("th", "td") and self._rows and self._text is not None:
            self._rows[-1].append("".join(self._text))
        elif tag == "table" and self._rows is not None and self._heading:
            self.tables.setdefault(self._heading, self._rows)
            self._rows = None
        if tag in ("h2", "th", "td"):
            self._text = None


def _html_tables(path: Path) -> _Tables:
    parser = _Tables()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


def _ms(values: pd.Series, digits: int) -> str:
    v = np.asarray(values, dtype=float)
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f}"


def _expected(frame: pd.DataFrame, row: str, value: str, controllers: list[str],
              digits: int) -> list[list[str]]:  # fmt: skip
    rows = [[row, *controllers]]
    for item in dict.fromkeys(frame[row]):
        sub = frame[frame[row] == item]
        rows.append([item, *(_ms(sub[sub["controller"] == c][value], digits) for c in controllers)])
    per_seed = frame.groupby(["controller", "seed"])[value].mean()
    rows.append(["Average", *(_ms(per_seed[c], digits) for c in controllers)])
    return rows


def _markdown_row(cells: list[str], bold: bool = False) -> list[str]:
    return [f"**{cells[0]}**" if bold else cells[0], *cells[1:]]


def test_tables_hold_mean_and_std_over_seeds(results: Path) -> None:
    summary = pd.read_csv(results / "summary.csv")
    stations = pd.read_csv(results / "stations.csv")
    meters = pd.read_csv(results / "meters.csv")
    controllers = ["none", "fixed:600"]
    base = stations[stations["controller"] == "none"].set_index(["seed", "station"])["flow_veh_h"]
    fixed = stations[stations["controller"] == "fixed:600"].copy()
    fixed["gain"] = fixed["flow_veh_h"].to_numpy() - base.loc[
        list(zip(fixed["seed"], fixed["station"], strict=True))].to_numpy()  # fmt: skip
    totals = [["controller", "TTS (veh·h)", "throughput (veh)", "mean wait (s)", "p95 wait (s)",
               "over wait limit (%)", "max ramp queue (veh)", "incl. waiting to enter (veh)",
               "teleports", "insertion backlog at end (veh)"]]  # fmt: skip
    for c in controllers:
        runs = summary[summary["controller"] == c]
        totals.append([c, _ms(runs["tts_veh_h"], 1), _ms(runs["throughput_veh"], 0),
                       _ms(runs["ramp_wait_mean_s"], 1), _ms(runs["ramp_wait_p95_s"], 1),
                       _ms(runs["ramp_wait_over_limit_pct"], 2),
                       _ms(runs["max_ramp_queue_veh"], 0),
                       _ms(runs["max_ramp_queue_incl_backlog_veh"], 0), _ms(runs["teleports"], 0),
                       _ms(runs["backlog_end_veh"], 0)])  # fmt: skip
    expected = {
        OCC: _expected(stations, "station", "occ_dev_pct", controllers, 2),
        GAIN: _expected(fixed, "station", "gain", ["fixed:600"], 0),
        GREEN: _expected(meters, "meter", "green_share_pct", controllers, 1),
        TOTALS: totals,
    }
    assert expected[GAIN][-1][1] != "0 ± 0"  # the fixed rate changes the flows
    html = _html_tables(results / "report.html")
    markdown = (results / "report.md").read_text(encoding="utf-8")
    md_tables = markdown_tables(markdown)
    for heading, rows in expected.items():
        assert html.tables[heading] == rows, heading
        assert f"## {heading}" in markdown
        bold = heading != TOTALS
        shown = [rows[0], *rows[1:-1], _markdown_row(rows[-1], bold)]
        assert shown in md_tables, (heading, shown)
    assert "study:" not in markdown and not html.study_cells  # not glendale


def test_verdict_and_the_ramps_side_come_first(results: Path) -> None:
    summary = pd.read_csv(results / "summary.csv")
    ts = pd.read_parquet(results / "timeseries.parquet")
    html = _html_tables(results / "report.html")
    markdown = (results / "report.md").read_text(encoding="utf-8")
    headings = re.findall(r"^## (.+)$", markdown, flags=re.M)
    assert headings[:3] == ["Verdict", "The ramps' side", OCC]
    # The last analysis step's backlog at the meters, summed over meters, per seed.
    meters = ts[(ts["element"] == "meter") & (ts["k"] == ts["k"].max())]
    final = meters.groupby(["controller", "seed"])["backlog_veh"].sum()
    rows = [["controller", "insertion backlog at the end, network (veh)",
             "wait per vehicle, mean (s)", "wait p95 (s)", "over the wait limit (%)",
             "largest ramp queue incl. backlog (veh)", "ramp time per served vehicle (s)",
             "backlog at the metered ramps at the end (veh)",
             "mean queue per metered ramp incl. backlog (veh)"]]  # fmt: skip
    window = ts[(ts["element"] == "meter") & (ts["k"] >= 0)]
    for c in dict.fromkeys(summary["controller"]):
        runs = summary[summary["controller"] == c]
        mine = window[window["controller"] == c]
        queue = (mine["queue_veh"] + mine["backlog_veh"]).groupby(mine["seed"]).mean()
        rows.append([c, _ms(runs["backlog_end_veh"], 0), _ms(runs["ramp_wait_mean_s"], 1),
                     _ms(runs["ramp_wait_p95_s"], 1), _ms(runs["ramp_wait_over_limit_pct"], 2),
                     _ms(runs["max_ramp_queue_incl_backlog_veh"], 0),
                     _ms(runs["ramp_time_per_served_s"], 1),
                     _ms(final[c], 0), _ms(queue, 1)])  # fmt: skip
    assert html.tables["The ramps' side"] == rows
    # The verdict: the best TTS's paired difference to the other, with its t intervals, in veh·h
    # and as the mean of the per-seed percentage differences; a winner only when resolved.
    tts = summary.pivot(index="seed", columns="controller", values="tts_veh_h")
    best, other = tts.mean().sort_values(kind="stable").index[:2]
    mean, low, high = paired_ci((tts[best] - tts[other]).to_numpy())
    pct, plow, phigh = paired_ci((100 * (tts[best] - tts[other]) / tts[other]).to_numpy())
    resolved = plow > 0 or phigh < 0
    lead = (
        f"Best on TTS: {best} ({tts[best].mean():.1f} veh·h, mean over seeds)"
        if resolved
        else f"TTS: no winner, the difference between {best} and {other} is not resolved"
    )
    status = "resolved" if resolved else "the interval holds 0: not resolved"
    assert (f"{lead}; {best} against {other}: {mean:+.1f} veh·h (95 % CI [{low:+.1f}, "
            f"{high:+.1f}]), {pct:+.1f} % (95 % CI [{plow:+.1f}, {phigh:+.1f}] %), paired over 2 "
            f"seeds, {status}.") in markdown  # fmt: skip
    assert "not a ratio of the means" in markdown  # the method is stated
    assert "on throughput" in markdown.lower()


def test_verdict_on_one_seed_and_one_controller() -> None:
    from rampnet.report.verdict import verdict

    one_seed = pd.DataFrame(
        {
            "controller": ["none", "alinea"],
            "seed": [1, 1],
            "tts_veh_h": [120.0, 100.0],
            "throughput_veh": [900.0, 1000.0],
        }
    )
    text = verdict(one_seed)
    # One seed: no winner, however large the difference.
    assert text[0] == (
        "TTS: no winner, the difference between alinea and none is not resolved; alinea against "
        "none: -20.0 veh·h, -16.7 % on one seed (the spread over seeds is unknown)."
    )
    assert text[1].startswith("Throughput: no winner, the difference between alinea and none")
    assert not any("Best" in sentence for sentence in text)
    assert verdict(one_seed.iloc[:1]) == ["Only none ran: nothing to compare it with."]
    # Two seeds whose differences disagree in sign: not resolved, no winner.
    mixed = pd.DataFrame({"controller": ["a", "a", "b", "b"], "seed": [1, 2, 1, 2],
                          "tts_veh_h": [100.0, 110.0, 105.0, 104.0],
                          "throughput_veh": [1.0, 1.0, 1.0, 1.0]})  # fmt: skip
    assert verdict(mixed)[0].startswith("TTS: no winner, the difference between b and a")
    assert "the interval holds 0: not resolved" in verdict(mixed)[0]


def test_verdict_percentage_is_the_mean_of_per_seed_percentages() -> None:
    """The percentage is the mean of per-seed paired percentages (as the coordination table
    gives it), not the mean difference over the mean reference."""
    from rampnet.report.verdict import verdict

    a = [50.0, 190.0, 95.0]  # against b: -50 %, -5 %, -5 %: mean -20 %; ratio of means -16.7 %
    b = [100.0, 200.0, 100.0]
    summary = pd.DataFrame({"controller": ["a"] * 3 + ["b"] * 3, "seed": [1, 2, 3] * 2,
                            "tts_veh_h": a + b, "throughput_veh": [1.0] * 6})  # fmt: skip
    pct, low, high = paired_ci(np.array([-50.0, -5.0, -5.0]))
    sentence = verdict(summary)[0]
    assert f"{pct:+.1f} % (95 % CI [{low:+.1f}, {high:+.1f}] %)" in sentence
    assert "-20.0 %" in sentence and "-16.7" not in sentence
    assert sentence.startswith("TTS: no winner")  # the interval holds 0 on three seeds
    resolved = summary.assign(tts_veh_h=[90.0, 180.0, 91.0] + b)
    sentence = verdict(resolved)[0]
    assert sentence.startswith("Best on TTS: a (120.3 veh·h, mean over seeds); a against b: ")
    assert sentence.endswith("paired over 3 seeds, resolved.")


def test_plots_are_embedded(results: Path) -> None:
    text = (results / "report.html").read_text(encoding="utf-8")
    sources = re.findall(r'<img src="([^"]*)"', text)
    assert len(sources) == len(PLOTS)
    decoded = {base64.b64decode(s.removeprefix("data:image/png;base64,")) for s in sources}
    assert decoded == {(results / name).read_bytes() for name in PLOTS}
    assert "<link" not in text and "://" not in text  # no external assets
    markdown = (results / "report.md").read_text(encoding="utf-8")
    for name in PLOTS:
        assert f"]({name})" in markdown


def test_settings_and_versions(results: Path) -> None:
    markdown = (results / "report.md").read_text(encoding="utf-8")
    rows = markdown_rows(markdown)
    runs = json.loads((results / "runs.json").read_text())
    for key, value in runs["control"].items():
        shown = "–" if value is None else f"{value:g}" if isinstance(value, float) else value
        assert [key, f"{shown}"] in rows
    assert ["seeds", "1, 2"] in rows
    models = [["controller", "model file"], ["none", "–"], ["fixed:600", "–"]]
    assert models in markdown_tables(markdown)
    assert ["scenario", "corridor:2"] in rows
    if "versions" not in runs:  # until the run commands record them
        assert "runs.json records no software versions" in markdown


def test_versions_come_from_runs_json(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "v", "corridor:2")
    runs = json.loads((folder / "runs.json").read_text())
    runs["versions"] = {"python": "3.0.1", "numpy": "0.0.test"}  # not this environment's
    (folder / "runs.json").write_text(json.dumps(runs))
    html_path, md_path = write_report(folder)
    assert _html_tables(html_path).tables["Software versions"] == [
        ["package", "version"], ["python", "3.0.1"], ["numpy", "0.0.test"]]  # fmt: skip
    assert ["numpy", "0.0.test"] in markdown_rows(md_path.read_text(encoding="utf-8"))


def test_out_folder_links_the_plots_back(results: Path, tmp_path: Path) -> None:
    assert main(["report", str(results), "--out", str(tmp_path / "rep")]) == 0
    markdown = (tmp_path / "rep" / "report.md").read_text(encoding="utf-8")
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", markdown)
    assert len(links) == len(PLOTS)
    assert all((tmp_path / "rep" / link).resolve().is_file() for link in links)


def _browser(args: list[str], page: Path, profile: Path) -> subprocess.CompletedProcess[str]:
    binary = chromium()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--hide-scrollbars"]  # fmt: skip
    return subprocess.run([binary, *flags, *args, page.as_uri()], capture_output=True,
                          text=True, timeout=60, check=True)  # fmt: skip


def _console(stderr: str) -> list[str]:
    """The page's console messages in Chromium's log (``--enable-logging=stderr``)."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]


def test_report_renders_in_chromium(results: Path, tmp_path: Path) -> None:
    # A copy with a probe script: after load, count the images the browser decoded.
    probe = tmp_path / "probe.html"
    script = ('<script>addEventListener("load", () => { const i = [...document.images]; '
              'document.body.dataset.decoded = i.filter(x => x.complete && x.naturalWidth > 0)'
              '.length + "/" + i.length; });</script></body>')  # fmt: skip
    probe.write_text((results / "report.html").read_text(encoding="utf-8")
                     .replace("</body>", script), encoding="utf-8")  # fmt: skip
    run = _browser(["--dump-dom", "--enable-logging=stderr", "--v=0"], probe, tmp_path / "profile")
    dom = run.stdout
    assert f'data-decoded="{len(PLOTS)}/{len(PLOTS)}"' in dom
    assert _console(run.stderr) == []
    # The console check sees a page's console messages: a page that writes one fails it.
    noisy = tmp_path / "noisy.html"
    noisy.write_text("<html><body><script>console.error('probe 7')</script></body></html>")
    logged = _browser(["--dump-dom", "--enable-logging=stderr", "--v=0"], noisy,
                      tmp_path / "profile3").stderr  # fmt: skip
    assert any("probe 7" in line for line in _console(logged))
    rendered = _Tables()
    rendered.feed(dom)
    assert rendered.tables == _html_tables(results / "report.html").tables
    assert len(rendered.tables[OCC]) == 1 + 2 + 1  # header, S1, S2, Average

    shot = tmp_path / "shot.png"
    _browser(["--window-size=1280,4000", f"--screenshot={shot}"], results / "report.html",
             tmp_path / "profile2")  # fmt: skip
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.std() > 0.05  # not blank
    # Only the plots are in colour (the text and tables are grey): they were drawn.
    saturation = pixels.max(axis=2) - pixels.min(axis=2)
    assert (saturation > 0.3).sum() > 2000


#: summary.csv's columns before the waits were measured (``mean_ramp_delay_s``, since renamed).
_OLD_SUMMARY = ["controller", "seed", "tts_veh_h", "throughput_veh", "mean_occ_dev_pct",
                "mean_flow_veh_h", "mean_green_share_pct", "max_ramp_queue_veh",
                "mean_ramp_delay_s", "teleports", "backlog_end_veh"]  # fmt: skip
_OLD_METERS = ["controller", "seed", "meter", "green_share_pct", "mean_rate_veh_h",
               "max_queue_veh", "backlog_end_veh"]  # fmt: skip


def _fake_folder(path: Path, scenario: str | None, tables_title: str | None = None) -> Path:
    """A hand-made results folder with glendale names, one name the study lacks, no plots, in
    the files' columns before waits were measured."""
    controllers = ["none", "alinea", "alinea+q", "sindyc-mpc:model.json"]
    station_ids = ["CA-134E #1", "CA-2S #3", "Extra #1"]
    meter_ids = ["CA-134E OR #1", "Extra OR #1"]
    summary, stations, meters = [], [], []
    for i, c in enumerate(controllers):
        for seed in (1, 2):
            summary.append([c, seed, 100.0 + i, 1000.0 + seed, 5.0, 6000.0, 50.0, 10.0, 60.0,
                            float(i), 2.0])  # fmt: skip
            for j, s in enumerate(station_ids):
                stations.append([c, seed, s, 10.0 - i + seed, 6000.0 + 100 * i + 10 * j + seed])
            for s in meter_ids:
                meters.append([c, seed, s, 100.0 - 10 * i, 1800.0 - 100 * i, 5.0, 1.0])
    path.mkdir(parents=True)
    pd.DataFrame(summary, columns=_OLD_SUMMARY).to_csv(path / "summary.csv", index=False)
    pd.DataFrame(stations, columns=STATION_COLUMNS).to_csv(path / "stations.csv", index=False)
    pd.DataFrame(meters, columns=_OLD_METERS).to_csv(path / "meters.csv", index=False)
    if scenario is not None:
        (path / "runs.json").write_text(json.dumps({"scenario": scenario,
                                                    "controllers": controllers}))  # fmt: skip
    if tables_title is not None:
        (path / "tables.md").write_text(f"# {tables_title}\n\nSeeds: 1, 2.\n")
    return path


def test_study_figures_beside_ours_on_glendale(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "g", "glendale")
    html_path, md_path = write_report(folder)
    tables = _html_tables(html_path)
    occ = tables.tables[OCC]
    assert occ[0] == ["station", "none", "study: No Control", "alinea", "study: ALINEA",
                      "alinea+q", "sindyc-mpc:model.json", "study: SINDYc-MPC"]  # fmt: skip
    rows = {r[0]: r for r in occ[1:]}
    assert [rows["CA-134E #1"][i] for i in (2, 4, 7)] == ["18.37", "5.10", "5.73"]
    assert [rows["CA-2S #3"][i] for i in (2, 4, 7)] == ["3.71", "2.13", "1.57"]
    assert [rows["Extra #1"][i] for i in (2, 4, 7)] == ["–", "–", "–"]
    assert [rows["Average"][i] for i in (2, 4, 7)] == ["20.64", "8.31", "7.51"]
    assert rows["CA-134E #1"][1] == "11.50 ± 0.71"  # ours untouched: seeds give 11 and 12
    gain = tables.tables[GAIN]
    assert gain[0] == ["station", "alinea", "study: ALINEA", "alinea+q",
                       "sindyc-mpc:model.json", "study: SINDYc-MPC"]  # fmt: skip
    assert {r[0]: [r[2], r[5]] for r in gain[1:]} == {
        "CA-134E #1": ["3000", "3157"], "CA-2S #3": ["447", "694"], "Extra #1": ["–", "–"],
        "Average": ["1794", "1999"]}  # fmt: skip
    green = {r[0]: r for r in tables.tables[GREEN]}
    assert green["meter"][1:] == ["none", "alinea", "study: ALINEA", "alinea+q",
                                  "sindyc-mpc:model.json", "study: SINDYc-MPC"]  # fmt: skip
    assert [green["CA-134E OR #1"][i] for i in (3, 6)] == ["96.8", "93.2"]
    assert [green["Average"][i] for i in (3, 6)] == ["33.7", "39.2"]
    assert tables.study_cells[OCC] == 3 * (1 + 4)  # header and 4 rows per study column
    markdown = md_path.read_text(encoding="utf-8")
    assert has_row(markdown, "CA-134E #1", "11.50 ± 0.71", "18.37", "10.50 ± 0.71", "5.10")
    assert "It also reports PI-ALINEA, DMD-MPC, not run here." in markdown
    # optional files absent: no plots, models or settings sections
    assert "## Plots" not in markdown and "## Identified models" not in markdown
    assert "## Scenario and controller settings" in markdown
    assert "<img" not in html_path.read_text(encoding="utf-8")


def test_study_figures_only_for_glendale(tmp_path: Path) -> None:
    _, md = write_report(_fake_folder(tmp_path / "c", "corridor:2"))
    assert "study:" not in md.read_text(encoding="utf-8")
    # Without runs.json the scenario comes from the heading of tables.md.
    _, md = write_report(_fake_folder(tmp_path / "t", None, "glendale: none, alinea"))
    text = md.read_text(encoding="utf-8")
    assert "study: ALINEA" in text and "## Scenario and controller settings" not in text
    _, md = write_report(_fake_folder(tmp_path / "n", None))
    assert "study:" not in md.read_text(encoding="utf-8")


def test_study_data_module() -> None:
    from rampnet.networks.glendale import design

    glendale = design()
    station_ids = {s.id for s in glendale.stations}
    meter_ids = {m.id for m in glendale.meters}
    for table, names, half_digit in [(study.OCC_DEV_PCT, station_ids, 0.005),
                                     (study.FLOW_GAIN_VEH_H, station_ids, 0.5),
                                     (study.GREEN_SHARE_PCT, meter_ids, 0.05)]:  # fmt: skip
        assert set(table.values) == set(table.average) <= set(study.STUDY_CONTROLLERS)
        for controller, values in table.values.items():
            assert set(values) == names, (table.label, controller)
            mean = float(np.mean(list(values.values())))
            assert abs(mean - table.average[controller]) <= half_digit + 1e-9, table.label
    assert study.study_controller("alinea") == "alinea"
    assert study.study_controller("sindyc-mpc:m.json") == "sindyc-mpc"
    for other in ("alinea+q", "fixed:600", "fl-alinea", "sindyc-mpc:m.json+q"):
        assert study.study_controller(other) is None


def test_missing_or_broken_files_are_named(tmp_path: Path, capsys) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        write_report(tmp_path / "nowhere")
    folder = _fake_folder(tmp_path / "f", "glendale")
    (folder / "stations.csv").unlink()
    with pytest.raises(ConfigError, match=r"stations\.csv: missing"):
        write_report(folder)
    assert main(["report", str(folder)]) == 2
    assert "stations.csv" in capsys.readouterr().err

    folder = _fake_folder(tmp_path / "j", "glendale")
    (folder / "runs.json").write_text("{not json")
    with pytest.raises(ConfigError, match=r"runs\.json: not a readable JSON file"):
        write_report(folder)

    folder = _fake_folder(tmp_path / "c", "glendale")
    meters = pd.read_csv(folder / "meters.csv")
    meters.drop(columns="green_share_pct").to_csv(folder / "meters.csv", index=False)
    with pytest.raises(ConfigError, match=r"meters\.csv: missing columns \['green_share_pct'\]"):
        write_report(folder)
    meters.assign(green_share_pct="lots").to_csv(folder / "meters.csv", index=False)
    with pytest.raises(ConfigError, match=r"meters\.csv: column 'green_share_pct' is not numeric"):
        write_report(folder)
    (folder / "summary.csv").write_text("")
    with pytest.raises(ConfigError, match=r"summary\.csv: not a readable CSV"):
        write_report(folder)


def test_models_and_identification_sections(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "m", "glendale")
    runs = json.loads((folder / "runs.json").read_text())
    validation = "sindyc model ACCEPTED on 2 held-out trajectories\n  1-step RMSE 1.2 %"
    runs["identification"] = {"train_seeds": [101, 102], "train_dither_veh_h": 100.0,
                              "sindyc": {"model": "models/sindyc.json", "accepted": True,
                                         "validation": validation}}  # fmt: skip
    runs["failures"] = [{"controller": "alinea", "seed": 3, "error": "SimulationError: boom"}]
    (folder / "runs.json").write_text(json.dumps(runs))
    (folder / "models").mkdir()
    ids = {"station_ids": ["S1", "S2"], "meter_ids": ["M1"]}
    (folder / "models" / "sindyc.json").write_text(json.dumps(
        {"kind": "sindyc", **ids, "sindyc": {"coefficients": [[0.0, 1.5, 0.0], [2.0, 0.0, -1.0]]},
         "validation": {"accepted": True}}))  # fmt: skip
    (folder / "models" / "dmdc.json").write_text(json.dumps({"kind": "dmdc", **ids,
                                                             "validation": None}))  # fmt: skip
    html_path, md_path = write_report(folder)
    markdown = md_path.read_text(encoding="utf-8")
    assert has_row(markdown, "models/dmdc.json", "dmdc", "2", "1", "linear (A, B, c)", "–")
    assert has_row(markdown, "models/sindyc.json", "sindyc", "2", "1", "3 nonzero", "accepted")
    assert has_row(markdown, "train_seeds", "101, 102") and f"```\n{validation}\n```" in markdown
    assert "<pre>sindyc model ACCEPTED" in html_path.read_text(encoding="utf-8")
    assert has_row(markdown, "alinea", "3", "SimulationError: boom")
    assert "1 run(s) failed" in markdown
    (folder / "models" / "dmdc.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"dmdc\.json: expected a JSON object"):
        write_report(folder)


@pytest.fixture(scope="module")
def launched(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real short distributed DMD-MPC run on `single` whose coordinator is killed at step 4,
    with its report written by the command line."""
    out = tmp_path_factory.mktemp("launch")
    model = Path(__file__).resolve().parents[3] / "examples" / "models" / "single_dmdc.json"
    code = main([
        "launch", "--scenario", "single", "--controller", f"dmd-mpc:{model}",
        "--duration", "960", "--burn-in", "360", "--inject", "kill-coordinator@4",
        "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert code == 0
    assert main(["report", str(out)]) == 0
    return out


LAUNCH_PLOTS = [*PLOTS, QUEUE_FIGURE, f"figures/{DIAGNOSIS_FIGURE}",
                "figures/latency_histogram.png", "figures/solve_log.png"]  # fmt: skip


def test_launch_folder_report_holds_the_distributed_run(launched: Path) -> None:
    distributed = json.loads((launched / "distributed.json").read_text())
    faults = json.loads((launched / "fault_report.json").read_text())
    model = json.loads((launched / "coordinator" / "model.json").read_text())
    log = pd.read_csv(launched / "coordinator" / "solve_log.csv")
    html = _html_tables(launched / "report.html")
    markdown = (launched / "report.md").read_text(encoding="utf-8")
    for heading in ("Verdict", "The ramps' side", "Distributed run (distributed.json)",
                    "Coordinator solves (coordinator/solve_log.csv)",
                    "Model the coordinator used (coordinator/model.json)",
                    "Fault report (fault_report.json)", DIAGNOSIS_HEADING):  # fmt: skip
        assert f"## {heading}\n" in markdown, heading
    assert f"Only {distributed['controller']} ran: nothing to compare it with." in markdown
    horizon = json.loads((launched / "coordinator" / "mpc_config.json").read_text())["horizon"]
    assert f"### {distributed['controller']} (N = {horizon})\n" in markdown  # the diagnosis
    facts = dict(html.tables["Distributed run (distributed.json)"][1:])
    latency = distributed["latency_s"]
    assert facts["latency p50 / p99 / max (ms)"] == " / ".join(
        f"{1e3 * latency[k]:.1f}" for k in ("p50", "p99", "max"))  # fmt: skip
    assert facts["plans applied (share of meter-steps)"] == (
        f"{100 * distributed['plan_share']:.1f} %")  # fmt: skip
    assert facts["faults injected"] == "kill-coordinator@4"
    per_meter = distributed["sources_per_meter"]["M1"]
    assert per_meter["mpc"] > 0 and per_meter["local"] > 0  # plans, then the fallback
    shown = [k for k, v in per_meter.items() if v]
    rows = markdown_rows(markdown)
    assert ["meter", *shown, "misses"] in rows
    assert ["M1", *(str(per_meter[k]) for k in shown), str(distributed["misses"].get("M1", 0))
            ] in rows  # fmt: skip
    rss = distributed["agents"]["M1"]["max_rss_mib"]
    assert has_row(markdown, "M1", f"{rss:.1f}")
    solves = dict(html.tables["Coordinator solves (coordinator/solve_log.csv)"][1:])
    assert solves["steps logged"] == str(len(log))
    counts = log["status"].value_counts()
    assert solves["statuses"] == ", ".join(f"{s} {n}" for s, n in counts.items())
    verdict = "accepted" if model["validation"]["accepted"] else "rejected"
    assert dict(html.tables["Model the coordinator used (coordinator/model.json)"][1:])[
        "validation"].startswith(verdict)  # fmt: skip
    fault_facts = dict(html.tables["Fault report (fault_report.json)"][1:])
    assert fault_facts["TTS vs the fault-free run (veh·h)"] == (
        f"{faults['tts_veh_h']:.2f} vs {faults['tts_fault_free_veh_h']:.2f} "
        f"({faults['tts_change_pct']:.2f} %)")  # fmt: skip
    assert fault_facts["data lost"] == "0"
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", markdown)
    assert links == LAUNCH_PLOTS
    assert str(launched) not in markdown  # paths relative to the results folder


def test_launch_report_renders_in_chromium(launched: Path, tmp_path: Path) -> None:
    probe = tmp_path / "probe.html"
    script = ('<script>addEventListener("load", () => { const i = [...document.images]; '
              'document.body.dataset.decoded = i.filter(x => x.complete && x.naturalWidth > 0)'
              '.length + "/" + i.length; });</script></body>')  # fmt: skip
    probe.write_text((launched / "report.html").read_text(encoding="utf-8")
                     .replace("</body>", script), encoding="utf-8")  # fmt: skip
    run = _browser(["--dump-dom", "--enable-logging=stderr", "--v=0"], probe, tmp_path / "p")
    n = len(LAUNCH_PLOTS)
    assert f'data-decoded="{n}/{n}"' in run.stdout
    assert _console(run.stderr) == []


def test_older_folder_without_later_columns(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "old", "glendale")
    summary = pd.read_csv(folder / "summary.csv")
    summary.drop(columns=["teleports", "backlog_end_veh"]).to_csv(folder / "summary.csv",
                                                                 index=False)  # fmt: skip
    meters = pd.read_csv(folder / "meters.csv")
    meters.drop(columns=["backlog_end_veh"]).to_csv(folder / "meters.csv", index=False)
    html_path, _ = write_report(folder)
    totals = _html_tables(html_path).tables[TOTALS]
    assert [row[8] for row in totals[1:]] == ["–"] * 4  # teleports: not recorded
    assert [row[3] for row in totals[1:]] == ["–"] * 4  # waits: not measured then
    assert [row[2] for row in totals[1:]] == [_ms(summary[summary["controller"] == c]
                                                  ["throughput_veh"], 0)
                                              for c in summary["controller"].unique()]  # fmt: skip


def test_recorded_paths_inside_the_folder_are_relative(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "r", "glendale")
    runs = json.loads((folder / "runs.json").read_text())
    runs["models"] = {"sindyc-mpc:model.json": str(folder / "models" / "sindyc.json")}
    runs["scenario_file"] = str(folder / "scenario" / "scenario.toml")
    (folder / "runs.json").write_text(json.dumps(runs))
    _, md = write_report(folder)
    text = md.read_text(encoding="utf-8")
    assert has_row(text, "sindyc-mpc:model.json", "models/sindyc.json")
    assert has_row(text, "scenario file", "scenario/scenario.toml")
    assert str(folder) not in text


def test_an_mpc_folder_has_the_diagnosis_section(single_models, tmp_path: Path) -> None:
    """Per MPC a table of the closed-loop errors of the model and of persistence, the figures of
    rampnet.results.diagnosis, and one figure."""
    from rampnet.results.diagnosis import diagnose_folder

    _, out, _ = single_models
    html_path, md_path = write_report(out, tmp_path / "rep")
    markdown = md_path.read_text(encoding="utf-8")
    assert f"## {DIAGNOSIS_HEADING}\n" in markdown
    diagnosis = diagnose_folder(out)
    for e in diagnosis.errors.itertuples():
        n = diagnosis.horizons[e.controller]
        assert f"### {e.controller} (N = {n})\n" in markdown
        assert has_row(markdown, e.station, e.model_version, "model file", str(e.n_1step),
                       f"{e.rmse_model_1step_pct:.2f}", f"{e.rmse_persistence_1step_pct:.2f}",
                       e.better_1step, str(e.n_Nstep), f"{e.rmse_model_Nstep_pct:.2f}",
                       f"{e.rmse_persistence_Nstep_pct:.2f}", e.better_Nstep)  # fmt: skip
    header = ["station", "model version", "predicted by", "1-step: steps", "model 1-step RMSE (%)",
              "persistence 1-step RMSE (%)", "better 1-step", "4-step: steps",
              "model 4-step RMSE (%)", "persistence 4-step RMSE (%)", "better 4-step"]  # fmt: skip
    assert header in markdown_rows(markdown)
    assert f"](figures/{DIAGNOSIS_FIGURE})" in markdown
    assert (tmp_path / "rep" / "figures" / DIAGNOSIS_FIGURE).stat().st_size > 0
    sources = re.findall(r'<img src="([^"]*)"', html_path.read_text(encoding="utf-8"))
    assert len(sources) == len(PLOTS) + 2  # the diagnosis and the queue estimate (single's loops)


def test_an_alinea_only_folder_has_no_diagnosis_section(tmp_path: Path) -> None:
    out = tmp_path / "alinea"
    assert main(["compare", "--scenario", "single", "--controllers", "alinea", "--seeds", "1",
                 "--duration", "240", "--burn-in", "120", "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    _, md_path = write_report(out)
    markdown = md_path.read_text(encoding="utf-8")
    assert DIAGNOSIS_HEADING not in markdown and DIAGNOSIS_FIGURE not in markdown
    assert not (out / "figures" / DIAGNOSIS_FIGURE).exists()
    images = re.findall(r"!\[[^]]*\]\(([^)]+)\)", markdown)
    assert [i for i in images if i != QUEUE_FIGURE] == PLOTS and QUEUE_FIGURE in images


def _split(folder: Path, controllers: list[str], path: Path) -> Path:
    """A copy of ``folder`` with only the runs of ``controllers``."""
    shutil.copytree(folder, path)
    for name in ("summary.csv", "stations.csv", "meters.csv"):
        frame = pd.read_csv(path / name)
        frame[frame["controller"].isin(controllers)].to_csv(path / name, index=False)
    runs = json.loads((path / "runs.json").read_text())
    (path / "runs.json").write_text(json.dumps({**runs, "controllers": controllers}))
    return path


def test_several_folders_make_one_comparison(tmp_path: Path, capsys) -> None:
    whole = _fake_folder(tmp_path / "whole", "glendale")
    first = _split(whole, ["none", "alinea"], tmp_path / "first")
    second = _split(whole, ["alinea+q", "sindyc-mpc:model.json"], tmp_path / "second")
    assert main(["report", str(first), str(second)]) == 2  # --out is required
    assert "--out" in capsys.readouterr().err
    assert main(["report", str(first), str(second), "--out", str(tmp_path / "rep")]) == 0
    merged = _html_tables(tmp_path / "rep" / "report.html").tables
    alone = _html_tables(write_report(whole, tmp_path / "alone")[0]).tables
    for heading in (OCC, GAIN, GREEN, TOTALS, "The ramps' side"):
        assert merged[heading] == alone[heading], heading  # all four controllers, as one folder
    markdown = (tmp_path / "rep" / "report.md").read_text(encoding="utf-8")
    assert f"## Folder 1: {first}\n" in markdown and f"## Folder 2: {second}\n" in markdown
    assert f"{first}: none, alinea; {second}: alinea+q, sindyc-mpc:model.json" in markdown
    assert markdown.count("## Scenario and controller settings") == 2


def test_several_folders_refuse_a_run_twice_or_another_scenario(tmp_path: Path) -> None:
    whole = _fake_folder(tmp_path / "whole", "glendale")
    first = _split(whole, ["none", "alinea"], tmp_path / "first")
    second = _split(whole, ["alinea", "alinea+q"], tmp_path / "second")
    with pytest.raises(ConfigError) as caught:
        write_report([first, second], tmp_path / "rep")
    message = str(caught.value)
    assert "controller 'alinea' seed 1" in message and str(first) in message
    assert str(second) in message
    other = _fake_folder(tmp_path / "other", "corridor:2")
    with pytest.raises(ConfigError) as caught:
        write_report([first, other], tmp_path / "rep")
    message = str(caught.value)
    assert "'glendale'" in message and "'corridor:2'" in message
    assert str(first) in message and str(other) in message
    with pytest.raises(ConfigError, match="given twice"):
        write_report([first, first], tmp_path / "rep")
    runs = json.loads((second / "runs.json").read_text())
    (second / "runs.json").write_text(json.dumps({**runs, "control": {"duration_s": 60.0}}))
    (first / "runs.json").write_text(json.dumps({**runs, "control": {"duration_s": 120.0}}))
    with pytest.raises(ConfigError, match=r"other control settings \(duration_s 120\.0 vs 60\.0"):
        write_report([first, _split(whole, ["alinea+q"], tmp_path / "third"), second],
                     tmp_path / "rep")  # fmt: skip


def test_validation_records_are_not_listed_as_models(tmp_path: Path) -> None:
    folder = _fake_folder(tmp_path / "v", "glendale")
    (folder / "models").mkdir()
    ids = {"station_ids": ["S1", "S2"], "meter_ids": ["M1"]}
    (folder / "models" / "dmdc.json").write_text(json.dumps({"kind": "dmdc", **ids}))
    record = {"model": "models/dmdc.json", "kind": "dmdc", "validation": {"accepted": True}}
    (folder / "models" / "dmdc.validation.json").write_text(json.dumps(record))
    (folder / "models" / "dmdc.rejected.validation.json").write_text(json.dumps(record))
    text = write_report(folder)[1].read_text(encoding="utf-8")
    assert has_row(text, "models/dmdc.json", "dmdc", "2", "1")
    assert "dmdc.validation.json" not in text and "dmdc.rejected.validation.json" not in text
    assert "0 stations" not in text and not has_row(text, "models/dmdc.validation.json")


def test_the_scenario_file_is_the_bundled_name_or_relative(tmp_path: Path) -> None:
    from rampnet.networks import cache_root

    folder = _fake_folder(tmp_path / "b", "corridor:2")
    runs = json.loads((folder / "runs.json").read_text())
    for built in (
        cache_root() / "networks" / "corridor_2-0123abcd" / "corridor_2.toml",
        Path("/elsewhere/.cache/rampnet/networks/corridor_2-99/corridor_2.toml"),
    ):
        (folder / "runs.json").write_text(json.dumps({**runs, "scenario_file": str(built)}))
        text = write_report(folder)[1].read_text(encoding="utf-8")
        assert has_row(
            text, "scenario file", "bundled scenario corridor:2 (built in rampnet's network cache)"
        )
        assert str(built) not in text
    mine = tmp_path / "scenarios" / "mine.toml"
    (folder / "runs.json").write_text(json.dumps({**runs, "scenario": "mine",
                                                  "scenario_file": str(mine)}))  # fmt: skip
    text = write_report(folder)[1].read_text(encoding="utf-8")
    assert has_row(text, "scenario file", "../scenarios/mine.toml")
