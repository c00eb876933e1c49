"""Reports: Markdown with PNG figures, and the same report as one self-contained HTML page.

Every report (``motionpatterns report``, ``motionpatterns demo``) is written as
Markdown lines and then by :func:`write_report`, which also renders it to HTML
with :func:`markdown_to_html`: a small renderer of the Markdown the reports use
(headings, paragraphs, pipe tables, fenced code, images, inline code and bold).
Images become ``data:`` URIs, so the page needs no other file and no network.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from pathlib import Path

from motionpatterns.errors import InputError

_HEADING = re.compile(r"^(#{1,6})\s+(.*?)(?:\s+#+)?\s*$")
_TABLE_RULE = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_INLINE = re.compile(
    r"!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)|`(?P<code>[^`]+)`|\*\*(?P<bold>.+?)\*\*"
)
_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}
_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; }
th { background: #f3f3f3; }
img { max-width: 100%; }
pre { background: #f6f6f6; padding: 0.75rem; overflow-x: auto; }
"""


def _image(alt: str, src: str, base: Path) -> str:
    if re.match(r"^[a-z][a-z0-9+.-]*:", src, flags=re.IGNORECASE):
        raise InputError("a self-contained report embeds local figures only", field=src)
    path = base / src
    mime = _MIME.get(path.suffix.lower())
    if mime is None:
        raise InputError(f"figure type {path.suffix!r} cannot be embedded", path=path)
    try:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
    except OSError as exc:
        raise InputError("figure cannot be read", path=path) from exc
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'


def _inline(text: str, base: Path) -> str:
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos : m.start()]))
        if m["src"] is not None:
            out.append(_image(m["alt"], m["src"], base))
        elif m["code"] is not None:
            out.append(f"<code>{html.escape(m['code'])}</code>")
        else:
            out.append(f"<strong>{html.escape(m['bold'])}</strong>")
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


def _cells(line: str) -> list[str]:
    line = line.strip()
    if line.startswith("|"):
        line = line[1:]
    if line.endswith("|"):
        line = line[:-1]
    return [c.strip() for c in line.split("|")]


def _table(lines: list[str], base: Path) -> str:
    align = []
    for rule in _cells(lines[1]):
        right, left = rule.endswith(":"), rule.startswith(":")
        align.append("center" if left and right else "right" if right else "")

    def row(cells: list[str], tag: str) -> str:
        parts = []
        for k, c in enumerate(cells):
            a = align[k] if k < len(align) else ""
            style = f' style="text-align: {a}"' if a else ""
            parts.append(f"<{tag}{style}>{_inline(c, base)}</{tag}>")
        return "<tr>" + "".join(parts) + "</tr>"

    body = "\n".join(row(_cells(r), "td") for r in lines[2:])
    return (
        f"<table>\n<thead>{row(_cells(lines[0]), 'th')}</thead>\n<tbody>\n{body}\n</tbody>\n"
        "</table>"
    )


def markdown_to_html(
    text: str, base: str | Path = ".", *, title: str = "motionpatterns report"
) -> str:
    """One self-contained HTML page from the Markdown subset the reports use.

    Parameters
    ----------
    text : str
        Markdown: ``#`` headings, paragraphs, pipe tables (a header row, a rule
        row such as ``|---|---:|``, body rows), fenced code blocks, images
        ``![alt](figures/x.png)``, inline code and ``**bold**``. Anything else is
        shown as the text of a paragraph, escaped.
    base : str or Path
        Folder that image paths are relative to.
    title : str
        The page title.

    Returns
    -------
    str
        The HTML page; every image is embedded as a base64 ``data:`` URI.

    Raises
    ------
    InputError
        A figure that is missing, of a type that cannot be embedded, or remote.
    """
    base = Path(base)
    lines = text.splitlines()
    blocks: list[str] = []
    para: list[str] = []

    def flush() -> None:
        if para:
            blocks.append("<p>" + "\n".join(_inline(p, base) for p in para) + "</p>")
            para.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if stripped.startswith("```"):
            flush()
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            blocks.append(
                "<pre><code>" + html.escape("\n".join(lines[i + 1 : j])) + "</code></pre>"
            )
            i = j + 1
            continue
        m = _HEADING.match(stripped)
        if m:
            flush()
            n = len(m[1])
            blocks.append(f"<h{n}>{_inline(m[2], base)}</h{n}>")
        elif stripped.startswith("|") and i + 1 < len(lines) and _TABLE_RULE.match(lines[i + 1]):
            flush()
            j = i + 2
            while j < len(lines) and lines[j].strip().startswith("|"):
                j += 1
            blocks.append(_table(lines[i:j], base))
            i = j
            continue
        elif not stripped:
            flush()
        else:
            para.append(stripped)
        i += 1
    flush()
    body = "\n".join(blocks)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n"
        f"<body>\n{body}\n</body>\n</html>\n"
    )


def write_report(markdown: str, out: str | Path, name: str = "report") -> Path:
    """Write ``out/NAME.md`` and the self-contained ``out/NAME.html``, each atomically.

    The figures the Markdown refers to must already be written (paths relative
    to ``out``). The HTML is rendered before anything is written, so a missing
    figure leaves both files as they were.

    Returns
    -------
    Path
        The Markdown file; the HTML file is next to it.
    """
    from motionpatterns.io._atomic import atomic_file

    out = Path(out)
    heading = next((m[2] for m in map(_HEADING.match, markdown.splitlines()) if m), None)
    page = markdown_to_html(markdown, out, title=heading or "motionpatterns report")
    md, page_path = out / f"{name}.md", out / f"{name}.html"
    with atomic_file(md) as tmp:
        tmp.write_text(markdown if markdown.endswith("\n") else markdown + "\n")
    with atomic_file(page_path) as tmp:
        tmp.write_text(page)
    return md


def write_model_report(models: Sequence[Path], out: Path) -> Path:
    """Write ``out/report.md``, ``out/report.html`` and the figures of library files.

    For every task: the credible relevance table, a forest plot of the occurrence
    probabilities of its phases, and its generalized trajectory with the 94% band
    over normalised time (when the model has a trajectory part).
    """
    from motionpatterns import plotting
    from motionpatterns._progress import progress
    from motionpatterns.model import plot_relevance
    from motionpatterns.recognize import MotionLibrary

    out = Path(out)
    figures = out / "figures"
    lines = ["# motionpatterns model report", ""]
    for path in progress(models, desc="report", unit="model"):
        lib = MotionLibrary.load(path)
        stem = Path(path).stem
        lines += [f"## {Path(path).name}", "", f"tasks: {', '.join(lib.tasks)}", ""]
        diag = lib.sampler_diagnostics()
        if diag is None:
            lines += [
                f"posterior: {lib.method} (closed form; one chain of independent draws, "
                "chain diagnostics do not apply)",
                "",
            ]
        else:
            lines += [
                f"posterior: NUTS, {diag['chains']} chains x {diag['draws']} draws; max r-hat "
                f"{diag['rhat_max']:.3f} ({diag['rhat_var']}), min bulk ESS "
                f"{diag['ess_bulk_min']:.0f} ({diag['ess_bulk_var']}), min tail ESS "
                f"{diag['ess_tail_min']:.0f}, {diag['divergences']} divergent transitions",
                "",
            ]
        table = lib.relevance()
        for task in lib.tasks:
            rel = table[(table["task"] == task) & table["relevant"]]
            lines += [
                f"### {task}",
                "",
                "| phase | kind | feature | P(relevant) |",
                "|---|---|---|---:|",
            ]
            lines += [
                f"| {r.phase} | {r.kind} | {r.feature} | {r.prob_relevant:.2f} |"
                for r in rel.itertuples()
            ]
            lines.append("")
            name = f"{stem}_{task}_relevance.png"
            plotting.save_figure(
                plot_relevance(
                    lib.model_.idata,
                    kind="dir",
                    task=task,
                    phase=lib.task_phases_[task],
                    min_mean=0.05,
                ),
                figures / name,
            )
            lines += [f"![{task} relevance](figures/{name})", ""]
            if lib.trajectory:
                g = lib.generalized(task)
                name = f"{stem}_{task}_generalized.png"
                plotting.save_figure(
                    plotting.plot_generalized_time(
                        g["mean"],
                        g["low"],
                        g["high"],
                        units=lib.units_ or None,
                        title=f"{task}: generalized trajectory",
                    ),
                    figures / name,
                )
                lines += [f"![{task} generalized](figures/{name})", ""]
    return write_report("\n".join(lines) + "\n", out)
