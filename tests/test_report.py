"""Reports: the Markdown subset rendered to one self-contained HTML page, written atomically."""

from __future__ import annotations

import base64

import pytest

from motionpatterns.errors import InputError
from motionpatterns.report import markdown_to_html, write_report

PNG = b"\x89PNG\r\n\x1a\n" + b"\x00" * 16

TEXT = """# Title <1>

A paragraph with `code`, **bold** and a < sign
on two lines.

| phase | value |
|---|---:|
| reach | 1.5 |
| lift | **2** |

```
raw <text> | not a table
|---|
```

![a figure](figures/f.png)
"""


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "f.png").write_bytes(PNG)
    return tmp_path


def test_blocks_and_inline_markup(folder):
    page = markdown_to_html(TEXT, folder, title="T")
    assert page.startswith("<!DOCTYPE html>") and "<title>T</title>" in page
    assert "<h1>Title &lt;1&gt;</h1>" in page
    assert "<p>A paragraph with <code>code</code>, <strong>bold</strong> and a &lt; sign\n" in page
    assert '<th>phase</th>\n<th style="text-align:right">value</th>' in page
    assert '<td>reach</td>\n<td style="text-align:right">1.5</td>' in page
    assert '<td style="text-align:right"><strong>2</strong></td>' in page
    assert "<pre><code>raw &lt;text&gt; | not a table\n|---|\n</code></pre>" in page
    assert page.count("<table>") == 1


def test_commonmark_beyond_the_old_subset(folder):
    text = (
        "# R\n\n- one\n- *two*\n\n1. first\n\n> quoted\n\n[link](other.md)\n\n"
        "<script>alert(1)</script>\n\n| a | b |\n|:---|:---:|\n| `x|y` | 2 |\n"
    )
    page = markdown_to_html(text, folder)
    assert "<ul>\n<li>one</li>\n<li><em>two</em></li>\n</ul>" in page
    assert "<ol>\n<li>first</li>\n</ol>" in page and "<blockquote>" in page
    assert '<a href="other.md">link</a>' in page
    assert "<script>" not in page and "&lt;script&gt;" in page  # raw HTML is text
    assert '<th style="text-align:left">a</th>' in page
    assert '<th style="text-align:center">b</th>' in page


def test_image_paths_with_spaces_and_in_tables(folder):
    (folder / "figures" / "a b.png").write_bytes(PNG)
    data = base64.b64encode(PNG).decode()
    page = markdown_to_html("| f |\n|---|\n| ![x](<figures/a b.png>) |\n", folder)
    assert f'<td><img alt="x" src="data:image/png;base64,{data}"></td>' in page


def test_images_are_embedded(folder):
    page = markdown_to_html(TEXT, folder)
    data = base64.b64encode(PNG).decode()
    assert f'<img alt="a figure" src="data:image/png;base64,{data}">' in page
    assert "figures/f.png" not in page


@pytest.mark.parametrize(
    ("image", "needle"),
    [("figures/missing.png", "missing.png"), ("https://x.org/a.png", "local"), ("f.gif", "gif")],
)
def test_bad_images_are_errors_and_nothing_is_written(folder, image, needle):
    (folder / "f.gif").write_bytes(b"GIF89a")
    with pytest.raises(InputError, match=needle):
        write_report(f"# R\n\n![x]({image})\n", folder)
    assert not (folder / "report.md").exists() and not (folder / "report.html").exists()


def test_write_report_writes_both_files(folder):
    md = write_report(TEXT, folder, name="r")
    assert md == folder / "r.md" and md.read_text() == TEXT
    page = (folder / "r.html").read_text()
    assert "<title>Title &lt;1&gt;</title>" in page
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []  # no temp files
