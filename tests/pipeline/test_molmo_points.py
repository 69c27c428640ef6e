"""The one parser of Molmo's point formats (v1 percent tags, Molmo2 0-1000 coords):
hand-written cases, then property-based ones (hypothesis): valid tags embedded in noise
are recovered exactly, and any text parses without an error."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.localize.molmo_points import MolmoPointsError, PointParse, parse_points

W, H = 640, 480


def uvs(p: PointParse) -> list[tuple[float, float]]:
    return [pt.uv for pt in p.points]


# ----------------------------------------------------------------------------- by hand


def test_molmo_v1_single_point() -> None:
    p = parse_points('<point x="61.5" y="40.2" alt="mug">mug</point>', W, H)
    assert uvs(p) == [pytest.approx((0.615 * W, 0.402 * H))]
    assert p.points[0].label == "mug" and p.points[0].source == "point" and p.tags == 1


def test_molmo_v1_several_points_in_order_of_their_index() -> None:
    p = parse_points('<points x2="30.5" y2="40" x1="10" y1="20" alt="objects">objects</points>',
                     W, H)
    assert uvs(p) == [pytest.approx((64.0, 96.0)), pytest.approx((0.305 * W, 0.4 * H))]
    assert {pt.label for pt in p.points} == {"objects"}
    assert {pt.source for pt in p.points} == {"points"}


def test_molmo2_coords_are_image_index_then_id_x_y_on_0_to_1000() -> None:
    p = parse_points('<points coords="1 1 523 412 2 173 600" alt="box">box</points>', W, H)
    assert uvs(p) == [pytest.approx((523 / 1000 * W, 412 / 1000 * H)),
                      pytest.approx((173 / 1000 * W, 600 / 1000 * H))]
    assert [pt.source for pt in p.points] == ["coords", "coords"]


def test_molmo2_self_closing_and_several_image_groups() -> None:
    p = parse_points('Here: <points coords="1 1 100 200;2 1 900 800" alt="cans"/> done', W, H)
    assert uvs(p) == [pytest.approx((64.0, 96.0)), pytest.approx((576.0, 384.0))]
    assert {pt.label for pt in p.points} == {"cans"}


def test_there_are_none() -> None:
    p = parse_points("There are none.", W, H)
    assert p.points == () and p.none_said and p.tags == 0
    assert "says there are none" in p.summary()


def test_attributes_in_any_order_and_quoting() -> None:
    text = "<point alt='red cup' y=40 x=\"60\">red cup</point><POINT Y='10' X='20'>can</POINT>"
    p = parse_points(text, W, H)
    assert uvs(p) == [pytest.approx((384.0, 192.0)), pytest.approx((128.0, 48.0))]
    assert [pt.label for pt in p.points] == ["red cup", "can"]  # alt, else the text


def test_noise_around_tags_and_mixed_formats() -> None:
    text = ('Sure! I found them:\n<point x="10" y="10" alt="a">a</point>, and also '
            '<points coords="1 1 500 500" alt="b">b</points>. <b>bold</b> 3 < 4 > 2')
    p = parse_points(text, W, H)
    assert uvs(p) == [pytest.approx((64.0, 48.0)), pytest.approx((320.0, 240.0))]
    assert p.malformed == 0 and p.tags == 2


def test_duplicates_merge_into_the_earlier_point() -> None:
    text = ('<points x1="50" y1="50" x2="50.2" y2="50.1" x3="70" y3="50"></points>'
            '<point x="50.3" y="49.9" alt="mug">mug</point>')
    p = parse_points(text, W, H)
    assert uvs(p) == [pytest.approx((320.0, 240.0)), pytest.approx((448.0, 240.0))]
    assert p.merged == 2
    assert p.points[0].label == "mug"  # an unnamed point takes the name of its duplicate
    assert len(parse_points(text, W, H, merge_px=0).points) == 4


def test_points_off_the_image_are_dropped_and_the_edge_is_kept() -> None:
    text = ('<point x="101" y="50">a</point><point x="-3" y="5">b</point>'
            '<points coords="1 1 1001 10 2 1000 1000"/><point x="100" y="0">c</point>')
    p = parse_points(text, W, H)
    assert p.outside == 3
    assert uvs(p) == [(W - 1.0, H - 1.0), (W - 1.0, 0.0)]  # f = 1 clipped onto the last pixel


def test_unreadable_coordinates_are_counted_not_fatal() -> None:
    text = ('<point x="abc" y="1">a</point><point x="5">b</point>'
            '<points x1="1" y1="1" x2="3"></points><points coords="1 1 500 500 2 10"/>'
            '<point x="nan" y="inf">c</point>')
    p = parse_points(text, W, H)
    assert uvs(p) == [pytest.approx((6.4, 4.8)), pytest.approx((320.0, 240.0))]
    assert p.malformed == 5


def test_a_missing_closing_tag_keeps_the_alt_only() -> None:
    p = parse_points('<point x="10" y="10" alt="pear"> and then a lot of prose', W, H)
    assert [pt.label for pt in p.points] == ["pear"]
    p = parse_points('<point x="10" y="10"> and then a lot of prose', W, H)
    assert [pt.label for pt in p.points] == [""]


def test_labels_are_unescaped_collapsed_and_bounded() -> None:
    p = parse_points('<point x="1" y="1" alt="Tom&apos;s   big\nmug">x</point>', W, H)
    assert p.points[0].label == "Tom's big mug"
    long = "a" * 500
    assert len(parse_points(f'<point x="1" y="1" alt="{long}">x</point>', W, H)
               .points[0].label) == 80


def test_bad_inputs_are_typed_errors() -> None:
    with pytest.raises(MolmoPointsError, match="is text"):
        parse_points(None, W, H)  # type: ignore[arg-type]
    with pytest.raises(MolmoPointsError, match="positive integers"):
        parse_points("", 0, H)


def test_garbage_gives_nothing() -> None:
    for text in ("", "<<<>>>", "<point", "<points coords=>", "point x=1 y=2", "\x00\uffff",
                 "<pointer x='1' y='1'>", "<point_x x='1' y='1'>"):
        p = parse_points(text, W, H)
        assert p.points == (), text


# ----------------------------------------------------------------------------- properties

GRID = 20  # cells per side; distinct cells are >= 14 px apart, far beyond MERGE_PX

noise = st.text(st.characters(blacklist_characters="<>", blacklist_categories=("Cs",)),
                max_size=30)
labels = st.text(st.characters(whitelist_categories=("Ll", "Lu", "Nd"),
                               whitelist_characters=" -"), max_size=15)


@st.composite
def point_in_cell(draw: st.DrawFn, cell: tuple[int, int]) -> tuple[float, float]:
    """A point (percent x, percent y) near the cell's centre."""
    jx = draw(st.floats(-1.0, 1.0))
    jy = draw(st.floats(-1.0, 1.0))
    return ((cell[0] + 0.5) * 100 / GRID + jx, (cell[1] + 0.5) * 100 / GRID + jy)


def _attr(name: str, value: str, quote: str) -> str:
    return f"{name}={quote}{value}{quote}"


@st.composite
def answers(draw: st.DrawFn) -> tuple[str, list[tuple[float, float, str]]]:
    """A noisy answer with random valid tags, and the points it holds in order
    (u, v [px], label)."""
    cells = draw(st.lists(st.tuples(st.integers(0, GRID - 1), st.integers(0, GRID - 1)),
                          min_size=0, max_size=12, unique=True))
    pts = [draw(point_in_cell(c)) for c in cells]
    parts: list[str] = [draw(noise)]
    expected: list[tuple[float, float, str]] = []
    i = 0
    while i < len(pts):
        form = draw(st.sampled_from(["point", "points", "coords"]))
        n = 1 if form == "point" else draw(st.integers(1, 3))
        group, i = pts[i:i + n], i + n
        label = draw(labels)
        q = draw(st.sampled_from(['"', "'", ""]))
        attrs: list[str] = []
        if form == "point":
            x, y = f"{group[0][0]:.1f}", f"{group[0][1]:.1f}"
            attrs = [_attr("x", x, q), _attr("y", y, q)]
            fr = [(float(x) / 100, float(y) / 100)]
        elif form == "points":
            fr = []
            for k, (x, y) in enumerate(group, 1):
                xs, ys = f"{x:.2f}", f"{y:.2f}"
                attrs += [_attr(f"x{k}", xs, q), _attr(f"y{k}", ys, q)]
                fr.append((float(xs) / 100, float(ys) / 100))
        else:
            ints = [(round(x * 10), round(y * 10)) for x, y in group]
            coords = " ".join(["1"] + [f"{k} {x} {y}" for k, (x, y) in enumerate(ints, 1)])
            attrs = [_attr("coords", coords, '"')]
            fr = [(x / 1000, y / 1000) for x, y in ints]
        # a point off the image, in the same tag form, sometimes
        if draw(st.booleans()) and form == "point":
            parts.append(f'<point x="{draw(st.floats(100.5, 400.0)):.1f}" y="50">far</point>')
        if label.strip():
            attrs.append(_attr("alt", label, '"'))
        attrs = draw(st.permutations(attrs))
        name = "point" if form == "point" else "points"
        parts.append(f"<{name} {' '.join(attrs)}>{label}</{name}>")
        parts.append(draw(noise))
        name_of = " ".join(label.split())
        expected += [(min(fx * W, W - 1.0), min(fy * H, H - 1.0), name_of) for fx, fy in fr]
    return "".join(parts), expected


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(answers())
def test_valid_tags_in_noise_are_recovered_exactly(case) -> None:
    text, expected = case
    p = parse_points(text, W, H)
    got = [(pt.uv[0], pt.uv[1], pt.label) for pt in p.points]
    assert len(got) == len(expected), (text, got, expected)
    for (gu, gv, gl), (eu, ev, el) in zip(got, expected):
        assert gu == pytest.approx(eu, abs=1e-9) and gv == pytest.approx(ev, abs=1e-9)
        assert gl == el
    assert p.merged == 0 and p.malformed == 0


TAGGY = st.sampled_from(['<point', '<points', '</point>', '</points>', ' x="', ' y="', ' x1=',
                         ' y2=', ' coords="', ' alt="', '"', "'", '>', '/>', ' ', ';', '-',
                         '12', '99.9', '1000', '1 1 500 500', 'nan', '1e400', 'mug', '&amp;',
                         'There are none.'])


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(max_size=200), st.lists(TAGGY, max_size=40).map("".join)),
       st.integers(1, 2000), st.integers(1, 2000))
def test_any_text_parses_to_points_on_the_image(text: str, width: int, height: int) -> None:
    p = parse_points(text, width, height)
    for pt in p.points:
        assert 0.0 <= pt.uv[0] <= width - 1 and 0.0 <= pt.uv[1] <= height - 1
        assert len(pt.label) <= 80
    assert min(p.tags, p.outside, p.merged, p.malformed) >= 0
    assert isinstance(p.summary(), str)
