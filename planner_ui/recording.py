"""Export a comparison as a `.viser` recording or a self-contained HTML player (no server)."""

from __future__ import annotations

import base64
from pathlib import Path

import viser

from planner_ui.comparison import ComparisonView, Layout
from planner_ui.variant import VariantScene

CLIENT_HTML = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


def client_html() -> str:
    """viser's shipped single-file web client (the same file `viser` serves itself)."""
    return CLIENT_HTML.read_text(encoding="utf-8")


def record(
    scenes: list[VariantScene], *, layout: Layout = "lanes", signal: str | None = "effort"
) -> bytes:
    """The comparison played once from the first to the last frame, as `.viser` bytes.

    A private loopback server (ephemeral port, no clients) hosts the scene while it is
    serialised, so a live view of the same comparison is never disturbed."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        view = ComparisonView(server, scenes, layout=layout, signal=signal)
        serializer = server.get_scene_serializer()
        for k in range(1, view.n_frames):
            serializer.insert_sleep(view.dt_s)
            view.show_frame(k)
        serializer.insert_sleep(view.dt_s)
        return serializer.serialize()
    finally:
        server.stop()


def embed_html(recording: bytes, title: str = "ExecHOI comparison") -> str:
    """viser's client with the recording embedded (what StateSerializer.as_html produces)."""
    page = client_html()
    inject = (
        f'<script>window.__VISER_EMBED_DATA__="{base64.b64encode(recording).decode("ascii")}";'
        "window.__VISER_EMBED_CONFIG__={darkMode:false};</script>"
    )
    page = page.replace("<title>Viser</title>", f"<title>{title}</title>", 1)
    head_end = page.index("</head>")
    return page[:head_end] + inject + page[head_end:]
