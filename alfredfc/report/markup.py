"""The page's HTML building blocks: escaping, tables, embedded pictures, the page itself and its stylesheet
(``report.css``, package data). Every string from the data goes through ``e``."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from importlib import resources

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
SECTIONS = (
    ("paper", "The paper's table and this build's"),
    ("composition", "Composition per split"),
    ("rejects", "Rejects"),
    ("masks", "Masks of the placed object"),
    ("coverage", "Types the detector can name"),
    ("detection", "Detection"),
    ("regions", "Regions"),
    ("gallery", "Gallery"),
    ("manifest", "Provenance"),
)


def e(value) -> str:
    """Escape any value for HTML text or a quoted attribute."""
    return html.escape(str(value), quote=True)


@dataclass(frozen=True)
class Raw:
    """A table cell that is already HTML (made here from escaped parts)."""

    html: str


def _cell(value, number: bool) -> str:
    if isinstance(value, Raw):
        return f"<td>{value.html}</td>"
    if isinstance(value, float):
        value = f"{value:.3g}" if abs(value) < 1 else f"{value:.1f}"
    return f'<td class="n">{e(value)}</td>' if number else f"<td>{e(value)}</td>"


def table(headers: list, rows: list[list]) -> str:
    head = "".join(f"<th>{e(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(_cell(v, isinstance(v, (int, float)) and not isinstance(v, bool)) for v in row) + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def data_img(data: bytes, alt: str, kind: str = "png") -> str:
    return f'<img src="data:image/{kind};base64,{base64.b64encode(data).decode("ascii")}" alt="{e(alt)}">'


def charts(pngs: dict[str, bytes]) -> str:
    return '<div class="charts">' + "".join(data_img(data, name) for name, data in pngs.items()) + "</div>"


def share_bar(share: float) -> Raw:
    return Raw(f'<span class="bar" style="width:{round(120 * share)}px"></span> {share:.1%}')


def page(title: str, subtitle: str, sections: dict[str, str]) -> str:
    nav = "".join(f'<a href="#{key}">{e(name)}</a>' for key, name in SECTIONS)
    body = "".join(f'<section id="{key}"><h2>{e(name)}</h2>{sections[key]}</section>' for key, name in SECTIONS)
    return (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><title>{e(title)}</title>'
        f"<style>{stylesheet()}</style></head><body><header><h1>{e(title)}</h1><p>{e(subtitle)}</p></header>"
        f"<nav>{nav}</nav><main>{body}</main></body></html>\n"
    )


def stylesheet() -> str:
    return resources.files("alfredfc.report").joinpath("report.css").read_text(encoding="utf-8")
