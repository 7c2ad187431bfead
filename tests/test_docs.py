"""The documentation (mkdocs.yml, docs/): the site builds in strict mode, so a broken link, a
missing anchor or an API reference (mkdocstrings) that does not resolve fails the suite;
strict mode does catch them; the README's links resolve; every question on the findings
page has its command and its notebook entry (docs/findings.md)."""
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

needs_mkdocs = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None,
    reason="mkdocs / mkdocstrings not installed (the [test] and [docs] extras install them)")


def build(config, site):
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "--config-file", str(config), "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)


@needs_mkdocs
def test_site_builds_strictly(tmp_path):
    r = build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert r.returncode == 0, r.stdout + r.stderr
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for ref in ("sphles.sfs.register_model", "sphles.engine.Field", "sphles.engine.Pass",
                "sphles.schemes.base.Scheme", "sphles.io.snapshots.write_snapshot"):
        assert f'id="{ref}"' in api, ref
    assert (tmp_path / "site" / "findings" / "index.html").exists()


def broken_copy(tmp_path, findings_extra="", api_extra=""):
    """A copy of docs/ and mkdocs.yml in tmp_path with text appended to two pages."""
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs)
    for name, extra in (("findings.md", findings_extra), ("api.md", api_extra)):
        with open(docs / name, "a") as f:
            f.write(extra)
    cfg = (ROOT / "mkdocs.yml").read_text()
    cfg = cfg.replace("docs_dir: docs", f"docs_dir: {docs}")
    cfg = cfg.replace("paths: [src]", f"paths: [{ROOT / 'src'}]")
    assert str(docs) in cfg and str(ROOT / "src") in cfg
    (tmp_path / "mkdocs.yml").write_text(cfg)
    r = build(tmp_path / "mkdocs.yml", tmp_path / "site")
    return r.returncode, r.stdout + r.stderr


@needs_mkdocs
def test_strict_build_fails_on_a_broken_link_or_anchor(tmp_path):
    rc, out = broken_copy(tmp_path, findings_extra="\n[gone](notebook/no_such_page.md) "
                          "[no anchor](notebook/gizmo.md#no-such-section)\n")
    assert rc != 0
    assert "no_such_page.md" in out and "no-such-section" in out, out


@needs_mkdocs
def test_strict_build_fails_on_a_missing_api_reference(tmp_path):
    rc, out = broken_copy(tmp_path, api_extra="\n::: sphles.no_such_module\n")
    assert rc != 0
    assert "sphles.no_such_module" in out, out


def slugs(md):
    """The heading anchors of a Markdown file, as MkDocs' toc extension makes them."""
    from markdown.extensions.toc import slugify
    out = set()
    for line in md.split("\n"):
        m = re.match(r"#{1,6} (.*)", line)
        if m:
            out.add(slugify(m.group(1).replace("`", ""), "-"))
    return out


def test_readme_links_resolve():
    pytest.importorskip("markdown")
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert any(link.startswith("docs/findings.md") for link in links)
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        path, _, anchor = link.partition("#")
        target = ROOT / path
        assert target.exists(), link
        if anchor:
            assert anchor in slugs(target.read_text()), link


def test_findings_questions_have_command_and_notebook_entry():
    """Each question of docs/findings.md (the sections between the configuration table and
    the open questions) gives its answer in bold, a command block and a link into the
    notebook; the contents list links every section."""
    text = (ROOT / "docs" / "findings.md").read_text()
    sections = re.split(r"\n## ", text)[1:]
    titles = [s.split("\n", 1)[0] for s in sections]
    assert titles[0].startswith("Which configuration") and titles[-1] == "Open questions"
    for s in sections[1:-1]:
        title, body = s.split("\n", 1)
        assert "\n**" in body, title
        assert "```sh" in body, title
        assert "](notebook/" in body, title
    pytest.importorskip("markdown")
    anchors = slugs(text)
    for t in titles:
        from markdown.extensions.toc import slugify
        assert f"(#{slugify(t, '-')})" in text and slugify(t, "-") in anchors, t
    assert len(text.split("\n")) <= 350         # nine questions, each a screen or less
