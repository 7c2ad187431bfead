"""sphles study and sphles report (issue: the paper's whole study from one command)."""
import json
import re
import shutil
import time

import pytest

from sphles.cli import main
from sphles.config import ConfigError
from sphles.report import write_report
from sphles.study import StudyRunner, config_differences, load_study

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
BASE = ROOT / "examples" / "taylor_green_paper.toml"
COMMON = '["case.n=8", "run.t_end=0.04", "run.snapshot_times=[0.02]", "run.progress_interval=100.0"]'


def _study(tmp_path, runs, common=COMMON, name="tiny"):
    p = tmp_path / f"{name}.toml"
    p.write_text(f'[study]\nname = "{name}"\nbase = "{BASE}"\nset = {common}\n\n' + runs)
    return p


TWO = '''[[run]]
name = "wcmfm"
label = "WCMFM {n}^3"
figures = ["4", "5", "6", "7b", "8a", "8d"]

[[run]]
name = "sigma"
label = "SIGMA"
set = ['sfs.model="sigma"', "sfs.filter_width=1.0"]
figures = {"4" = "S {n}", "5" = "WCMFM + SIGMA {n}^3", "6" = "SIGMA", "7a" = "Delta = D_K"}
'''


@pytest.mark.parametrize("text, message", [
    ('[study]\nname = "x"\n[[run]]\nname = "a"\n', "needs base"),
    ('[study]\nbase = "nope.toml"\n[[run]]\nname = "a"\n', "no such file"),
    (f'[study]\nbase = "{BASE}"\n', "no [[run]]"),
    (f'[study]\nbase = "{BASE}"\ncolour = 1\n[[run]]\nname = "a"\n', "unknown key"),
    (f'[study]\nbase = "{BASE}"\n[[run]]\nname = "a"\n[[run]]\nname = "a"\n', "used twice"),
    (f'[study]\nbase = "{BASE}"\n[[run]]\nname = "../a"\n', "directory name"),
    (f'[study]\nbase = "{BASE}"\n[[run]]\nname = "a"\nfigures = ["9"]\n', "figures"),
    (f'[study]\nbase = "{BASE}"\n[[run]]\nname = "a"\nset = ["case.n=2"]\n', "run 'a'"),
    (f'[study]\nbase = "{BASE}"\n[[run]]\nname = "a"\nset = "case.n=8"\n', "list of strings"),
    (f'[study]\nbase = "{BASE}"\n[[run]\n', "malformed"),
])
def test_bad_study_files_are_clean_errors(tmp_path, capsys, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_study(p)
    assert main(["study", str(p), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sphles: error:")
    assert not (tmp_path / "out").exists()


def test_overrides_apply_in_order_study_run_cli(tmp_path):
    p = _study(tmp_path, '[[run]]\nname = "a"\nset = ["case.n=10"]\n[[run]]\nname = "b"\n')
    st = load_study(p, ["run.t_end=0.03"])
    a, b = st.runs
    assert a.config.case.n == 10 and b.config.case.n == 8        # run over study
    assert a.config.run.t_end == b.config.run.t_end == 0.03      # cli over both
    st = load_study(p, ["case.n=12"])
    assert [r.config.case.n for r in st.runs] == [12, 12]        # cli rescales the study
    assert config_differences(a.config_toml, b.config_toml) == [("case.n", 10, 8)]


def test_study_runs_skips_resumes_and_reports(tmp_path, capsys):
    p = _study(tmp_path, TWO)
    out = tmp_path / "out"
    assert main(["study", str(p), "-o", str(out), "--jobs", "2"]) == 0
    so = capsys.readouterr().out
    assert "study tiny: finished" in so and "report:" in so
    rec = json.loads((out / "study.json").read_text())
    assert {k: v["status"] for k, v in rec["runs"].items()} == {"wcmfm": "done",
                                                                "sigma": "done"}
    assert all(v["wall_run"] > 0 and v["wall_analyze"] > 0 for v in rec["runs"].values())
    for name in ("wcmfm", "sigma"):
        d = out / name
        assert (d / "series.csv").exists() and (d / "analysis" / "analysis.h5").exists()
        assert "sfs" in (d / "config.toml").read_text()
    assert 'model = "sigma"' in (out / "sigma" / "config.toml").read_text()
    # an ordinary run directory: sphles plot works on it
    assert main(["plot", str(out / "wcmfm"), str(out / "sigma"), "-o",
                 str(tmp_path / "p.png")]) == 0

    # the report: every image it shows is beside it, linked by a relative path
    index = out / "report" / "index.html"
    text = index.read_text()
    imgs = re.findall(r'<img src="([^"]+)"', text)
    assert {"fig5_energy.png", "fig5_spectra.png", "fig6_R.png", "fig8_energy.png",
            "fig4_tracers_t6.png"} <= set(imgs)
    assert all((index.parent / i).is_file() and "/" not in i for i in imgs)
    assert "<td>WCMFM 8³</td>" in text                          # {n} resolved
    from sphles.report import load_runs
    runs = {r.name: r for r in load_runs(out)[1]}
    assert runs["sigma"].figures["5"] == "WCMFM + SIGMA 8³" and runs["sigma"].sfs
    # the band tables (at the study's snapshot time; the report's are t = 9 and 14)
    from sphles.report import band_tables
    (t, (head, rows), (phead, prows)), = band_tables(list(runs.values()), times=(0.02,))
    assert t == 0.02 and [r[0] for r in rows] == ["WCMFM 8³", "SIGMA"]
    assert len(prows) == 1 and prows[0][:3] == ["SIGMA", "WCMFM 8³", "1"]
    assert band_tables(list(runs.values())) == []          # no snapshot at t = 9 or 14
    assert text.count("complete") >= 2 and "Machine:" in text

    # a second call does nothing: both runs are done
    mtime = (out / "wcmfm" / "series.csv").stat().st_mtime
    time.sleep(0.01)
    assert main(["study", str(p), "-o", str(out), "--no-report"]) == 0
    so = capsys.readouterr().out
    assert "(2 done, 0 to do" in so
    assert (out / "wcmfm" / "series.csv").stat().st_mtime == mtime

    # a longer end time resumes both from their checkpoints
    assert main(["study", str(p), "-o", str(out), "--no-report", "--set",
                 "run.t_end=0.06"]) == 0
    so = capsys.readouterr().out
    assert len(re.findall(r"^  (wcmfm|sigma)\s+resume\s+from t = 0.04", so, re.M)) == 2, so
    assert "resuming" in (out / "wcmfm" / "run.log").read_text()
    from sphles.io.series import read_series
    s = read_series(out / "wcmfm" / "series.csv")
    assert s["t"][-1] == pytest.approx(0.06) and (s["step"][1:] > s["step"][:-1]).all()

    # another configuration in the same directory is refused, unless --redo/--force
    assert main(["study", str(p), "-o", str(out), "--set", "fluid.eta=0.001"]) == 2
    err = capsys.readouterr().err
    assert "another configuration" in err and "fluid.eta" in err and "--force" in err


def test_failed_run_is_recorded_not_retried_and_redone_on_request(tmp_path, capsys):
    runs = ('[[run]]\nname = "ok"\n\n[[run]]\nname = "bad"\n'
            'set = ["run.density_band=[0.99999, 1.00001]"]\n')
    p = _study(tmp_path, runs)
    out = tmp_path / "out"
    assert main(["study", str(p), "-o", str(out), "--no-report"]) == 3
    so = capsys.readouterr().out
    assert "bad run stopped with exit 3" in so
    rec = json.loads((out / "study.json").read_text())["runs"]
    assert rec["bad"]["status"] == "failed" and rec["bad"]["exit"] == 3
    assert rec["ok"]["status"] == "done"
    assert "density_band" in (out / "bad" / "run.log").read_text()
    # not retried: it would fail the same way
    assert main(["study", str(p), "-o", str(out), "--dry-run"]) == 0
    so = capsys.readouterr().out
    assert re.search(r"bad\s+skip-failed", so) and re.search(r"ok\s+done", so)
    # the report marks it
    assert main(["report", str(out)]) == 0
    assert "stopped by the state check" in (out / "report" / "index.html").read_text()
    # --redo runs it again (and it fails again)
    assert main(["study", str(p), "-o", str(out), "--no-report", "--redo", "bad"]) == 3
    assert main(["study", str(p), "-o", str(out), "--redo", "nosuch"]) == 2


def test_only_runs_the_selected_runs_and_reports_all(tmp_path, capsys, monkeypatch):
    p = _study(tmp_path, TWO + '\n[[run]]\nname = "sigma_hi"\nset = ["case.n=10"]\n')
    out = tmp_path / "out"
    assert main(["study", str(p), "-o", str(out), "--no-report", "--only", "sigma*"]) == 0
    assert "1 not selected" in capsys.readouterr().out
    assert not (out / "wcmfm").exists()
    assert (out / "sigma" / "analysis" / "analysis.h5").exists()
    # the report shows a run not yet started with its planned configuration
    from sphles.report import load_runs, runs_table
    runs = {r.name: r for r in load_runs(out)[1]}
    assert runs["wcmfm"].status == "not started" and runs["wcmfm"].label == "WCMFM 8³"
    rows = {row[0]: row for row in runs_table(list(runs.values()))[1]}
    assert rows["wcmfm"][2:4] == ["8³", "none"] and rows["sigma"][3] == "sigma f = 1"
    assert rows["sigma_hi"][2] == "10³"
    # fig. 5's title names what is drawn: the run not started has no curve, so no "without"
    import sphles.report as report
    titles, draw = [], report.plot_energy_panels
    monkeypatch.setattr(report, "plot_energy_panels",
                        lambda runs, path, title, *a, **k: (titles.append(title),
                                                            draw(runs, path, title, *a, **k))[1])
    colours, spectra = [], report.plot_spectra
    monkeypatch.setattr(report, "plot_spectra", lambda curves, *a, **k: (
        colours.append([c["color"] for c in curves]), spectra(curves, *a, **k))[1])
    report.write_report(out)
    assert titles[0] == "WCMFM + SIGMA"
    # and its spectrum has the colour of its energy curve (the first drawn: C0)
    assert colours[0] == ["C0"]
    monkeypatch.undo()
    assert (out / "sigma_hi" / "analysis" / "analysis.h5").exists()
    # the rest later, into the same directory; the finished ones are not redone
    assert main(["study", str(p), "-o", str(out), "--only", "wcmfm"]) == 0
    so = capsys.readouterr().out
    assert re.search(r"sigma\s+not-selected", so) and "start wcmfm" in so
    assert "start sigma" not in so
    rec = json.loads((out / "study.json").read_text())
    assert {n: r["status"] for n, r in rec["runs"].items()} == {
        "wcmfm": "done", "sigma": "done", "sigma_hi": "done"}
    assert set(rec["definition"]) == {"wcmfm", "sigma", "sigma_hi"}
    # a pattern that matches nothing is an error before anything runs
    assert main(["study", str(p), "-o", str(out), "--only", "nosuch*"]) == 2
    assert "matches no run" in capsys.readouterr().err


def test_report_draws_fig7_per_method_and_resolution(tmp_path):
    runs = "".join(
        f'[[run]]\nname = "{name}"\nset = {sets}\nfigures = {{"7a" = "{lab}"}}\n\n'
        for name, sets, lab in (
            ("w", "[]", "Delta = 0"),
            ("w_f1", '[\'sfs.model="sigma"\', "sfs.filter_width=1"]', "Delta = D_K"),
            ("d", '[\'scheme.method="delta_plus_sph"\']', "Delta = 0"),
            ("d_f1", '[\'scheme.method="delta_plus_sph"\', \'sfs.model="sigma"\', '
                     '"sfs.filter_width=1"]', "Delta = D_K")))
    out = tmp_path / "out"
    assert main(["study", str(_study(tmp_path, runs)), "-o", str(out)]) == 0
    text = (out / "report" / "index.html").read_text()
    imgs = set(re.findall(r'<img src="([^"]+)"', text))
    assert {"fig7a_energy_wcmfm_8.png", "fig7a_energy_delta_plus_sph_8.png",
            "fig7c_spectra_wcmfm_8.png", "fig7c_spectra_delta_plus_sph_8.png"} <= imgs
    assert "(&delta;+-SPH + SIGMA, 8³)" in text and "(WCMFM + SIGMA, 8³)" in text
    assert text.count("Figure 7:") == 1
    # a study whose delta+-SPH runs have not started: one group, untagged names
    for name in ("d", "d_f1"):
        shutil.rmtree(out / name)
    text = write_report(out, tmp_path / "rep1").read_text()
    imgs = set(re.findall(r'<img src="([^"]+)"', text))
    assert {"fig7a_energy.png", "fig7c_spectra.png"} <= imgs
    assert not any("delta_plus_sph" in i or "_wcmfm_" in i for i in imgs)
    assert "(WCMFM + SIGMA)" in text and "&delta;+-SPH + SIGMA" not in text


@pytest.mark.parametrize("configs, title", [
    (["", '[sfs]\nmodel = "sigma"\nfilter_width = 1.0'], "WCMFM, without and with SIGMA"),
    (["", '[scheme]\nshifting = "closure"\ndensity_diffusion = 0.1'],
     "WCMFM, without and with noise mitigation"),
    (['[scheme]\nshifting = "closure"', '[scheme]\ndensity_diffusion = 0.1'],
     "WCMFM + noise mitigation"),
    (['[sfs]\nmodel = "sigma"\nfilter_width = 0.0'], "WCMFM"),
    (["", '[scheme]\nmethod = "delta_plus_sph"\n[sfs]\nmodel = "sigma"\nfilter_width = 2.0'],
     "WCMFM and delta+-SPH, without and with SIGMA"),
    (['[scheme]\nmethod = "delta_plus_sph"'] * 2, "delta+-SPH"),
])
def test_fig5_title_says_what_the_runs_are(configs, title):
    # the noise study's WCMFM-only figure once read "WCMFM and WCMFM + SIGMA" with no SFS in it
    from sphles.report import ReportRun, fig5_title
    runs = [ReportRun(f"r{k}", f"/nonexistent/r{k}", planned_config=c or "[run]\n")
            for k, c in enumerate(configs)]
    assert fig5_title(runs) == title


def test_interrupted_run_resumes_from_its_checkpoint(tmp_path, capsys):
    p = _study(tmp_path, '[[run]]\nname = "a"\nset = ["run.t_end=0.2"]\n')
    out = tmp_path / "out"
    st = load_study(p)
    # a run stopped part-way (as after SIGTERM): same configuration, checkpoint at t < t_end
    assert main(["run", str(BASE), "-o", str(out / "a"), "--no-plot", "--set", "case.n=8",
                 "--set", "run.t_end=0.2", "--set", "run.snapshot_times=[0.02]",
                 "--set", "run.max_steps=2", "--set", "run.progress_interval=100.0"]) == 0
    runner = StudyRunner(st, out)
    plan = runner.plan()
    assert [(r.name, a) for r, a, _ in plan] == [("a", "resume")]
    from sphles.study import checkpoint_time
    t_ck = checkpoint_time(out / "a")
    assert 0 < t_ck < 0.2 and runner._fraction(plan[0][0], "resume") == pytest.approx(t_ck / 0.2)
    # a run restarted without checkpoint starts from nothing, whatever series is left
    assert runner._fraction(plan[0][0], "run") == 0.0
    assert main(["study", str(p), "-o", str(out), "--no-report"]) == 0
    from sphles.io.series import read_series
    s = read_series(out / "a" / "series.csv")
    assert s["t"][-1] == pytest.approx(0.2)
    assert len(set(s["step"].tolist())) == len(s["step"])      # no step written twice
    assert "resuming" in (out / "a" / "run.log").read_text()


def test_example_studies_resolve():
    for name, n in (("paper_small", 24), ("paper", 256)):
        st = load_study(ROOT / "examples" / "studies" / f"{name}.toml")
        names = [r.name for r in st.runs]
        assert len(names) == 15
        figs = {f for r in st.runs for f in r.figures}
        assert figs == {"4", "5", "6", "7a", "7b", "8a", "8b", "8c", "8d", "8e"}
        assert st.runs[0].config.case.n == n
        # the base is the paper's configuration, unchanged apart from the overrides
        assert st.runs[0].config.scheme.viscous_limiter == "gizmo"
        fw = sorted(r.config.sfs.filter_width for r in st.runs if "7a" in r.figures)
        assert fw == [0.0, 0.5, 1.0, 2.0]
        ngb = sorted(r.config.scheme.n_ngb for r in st.runs if "7b" in r.figures)
        assert ngb == [64, 128, 200, 256]
