"""MkDocs hook for the documentation site (mkdocs.yml, ``hooks``).

The pages are also read in the repository itself, where a link to a file outside ``docs/`` (the
README, CONTRIBUTING.md, a benchmark script) works. The site holds only ``docs/``, so such a link
is shown there as its text and the file's path in the repository instead of a broken link; every
other link is still checked (``--strict``).
"""

import re

OUTSIDE_DOCS = re.compile(r"\[([^\]]+)\]\(\.\./([^)#\s]+)(#[^)\s]*)?\)")


def on_page_markdown(markdown, page, config, files, **kwargs):
    if "/" in page.file.src_uri:  # a page in a subfolder of docs/ links outside with ../../
        return markdown
    return OUTSIDE_DOCS.sub(lambda m: f"{m.group(1)} (`{m.group(2)}` in the repository)", markdown)
