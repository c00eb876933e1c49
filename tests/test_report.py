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
    assert '<th>phase</th><th style="text-align: right">value</th>' in page
    assert '<td>reach</td><td style="text-align: right">1.5</td>' in page
    assert "<strong>2</strong>" in page
    assert "<pre><code>raw &lt;text&gt; | not a table\n|---|</code></pre>" in page
    assert page.count("<table>") == 1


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
