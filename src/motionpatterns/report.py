"""Reports: Markdown with PNG figures, and the same report as one self-contained HTML page.

Every report (``motionpatterns report``, ``motionpatterns demo``) is written as
Markdown lines and then by :func:`write_report`, which also renders it to HTML
with :func:`markdown_to_html` (markdown-it-py: CommonMark and pipe tables; raw
HTML in the text is escaped, not passed through). Images become ``data:``
URIs, so the page needs no other file and no network.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from markdown_it import MarkdownIt
from markdown_it.token import Token

from motionpatterns.errors import InputError

#: the forest plot of a model report leaves out rows whose mean occurrence is at most this
FOREST_MIN_MEAN = 0.2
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


def _data_uri(src: str, base: Path) -> str:
    """The local figure ``src`` (relative to ``base``) as a base64 ``data:`` URI."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", src, flags=re.IGNORECASE):
        raise InputError("a self-contained report embeds local figures only", field=src)
    path = base / unquote(src)
    mime = _MIME.get(path.suffix.lower())
    if mime is None:
        raise InputError(f"figure type {path.suffix!r} cannot be embedded", path=path)
    try:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
    except OSError as exc:
        raise InputError("figure cannot be read", path=path) from exc
    return f"data:{mime};base64,{data}"


def _render_image(
    self: Any, tokens: Sequence[Token], idx: int, options: Any, env: dict[str, Any]
) -> str:
    tok = tokens[idx]
    alt = self.renderInlineAsText(tok.children or [], options, env)
    src = _data_uri(str(tok.attrGet("src") or ""), env["base"])
    return f'<img alt="{html.escape(alt)}" src="{src}">'


def _markdown() -> MarkdownIt:
    """The renderer: CommonMark with pipe tables, raw HTML escaped, images embedded."""
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    md.add_render_rule("image", _render_image)
    return md


def _first_heading(tokens: Sequence[Token]) -> str | None:
    for k, tok in enumerate(tokens[:-1]):
        if tok.type == "heading_open" and tokens[k + 1].type == "inline":
            return tokens[k + 1].content
    return None


def _page(body: str, title: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n"
        f"<body>\n{body}</body>\n</html>\n"
    )


def markdown_to_html(
    text: str, base: str | Path = ".", *, title: str = "motionpatterns report"
) -> str:
    """One self-contained HTML page from the Markdown of a report.

    Parameters
    ----------
    text : str
        Markdown (CommonMark with pipe tables), rendered by markdown-it-py; raw
        HTML in it is shown as text. Images ``![alt](figures/x.png)`` must be
        local PNG, JPEG or SVG files.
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
    md = _markdown()
    env = {"base": Path(base)}
    body = md.renderer.render(md.parse(text, env), md.options, env)
    return _page(body, title)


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
    from motionpatterns.io.atomic import atomic_file

    out = Path(out)
    heading = _first_heading(_markdown().parse(markdown))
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
    probabilities of its phases (:func:`~motionpatterns.plotting.plot_relevance_forest`,
    the features whose mean occurrence probability in a phase exceeds
    :data:`FOREST_MIN_MEAN`), and its generalized trajectory with the 94% band
    over normalised time (when the model has a trajectory part).
    """
    from motionpatterns import plotting
    from motionpatterns._progress import progress
    from motionpatterns.recognize import MotionLibrary
    from motionpatterns.recognize.weights import describe_feature_weight

    out = Path(out)
    figures = out / "figures"
    lines = ["# motionpatterns model report", ""]
    from motionpatterns.model.methods import method_label

    for path in progress(models, desc="report", unit="model"):
        lib = MotionLibrary.load(path)
        stem = Path(path).stem
        lines += [f"## {Path(path).name}", "", f"tasks: {', '.join(lib.tasks)}", ""]
        diag = lib.sampler_diagnostics()
        if diag is None:
            lines += [
                f"posterior: {method_label(lib.method)}; one chain of independent draws, "
                "chain diagnostics do not apply",
                "",
            ]
        else:
            kept = f"{diag['draws']} draws"
            if "draws_sampled" in diag and diag.get("thin", 1) != 1:
                kept += f" (thinned by {diag['thin']} from {diag['draws_sampled']})"
            lines += [
                f"posterior: NUTS, {diag['chains']} chains x {kept}; max r-hat "
                f"{diag['rhat_max']:.3f} ({diag['rhat_var']}), min bulk ESS "
                f"{diag['ess_bulk_min']:.0f} ({diag['ess_bulk_var']}), min tail ESS "
                f"{diag['ess_tail_min']:.0f}, {diag['divergences']} divergent transitions",
                "",
            ]
        lines += [
            describe_feature_weight(lib),
            "",
            lib.describe_frames(),
            "",
            lib.describe_alignment(),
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
                plotting.plot_relevance_forest(
                    lib.model_.fit_groups,
                    kind="dir",
                    task=task,
                    phase=lib.task_phases_[task],
                    min_mean=FOREST_MIN_MEAN,
                ),
                figures / name,
            )
            lines += [
                f"![{task} relevance](figures/{name})",
                "",
                f"Forest plot: the features whose mean occurrence probability in a phase "
                f"exceeds {FOREST_MIN_MEAN:g}; mean and 94% HDI.",
                "",
            ]
            if lib.trajectory:
                g = lib.generalized(task)
                name = f"{stem}_{task}_generalized.png"
                plotting.save_figure(
                    plotting.plot_generalized_time(
                        g["mean"],
                        g["low"],
                        g["high"],
                        units=lib.units_ or None,
                        task=task,
                    ),
                    figures / name,
                )
                lines += [f"![{task} generalized](figures/{name})", ""]
    return write_report("\n".join(lines) + "\n", out)
