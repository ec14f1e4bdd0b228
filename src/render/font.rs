//! The bitmap font shipped in `assets/fonts/` and the layout of one caption line.
//!
//! The font is a plain-text grid (see the file's header), parsed once into an atlas: one
//! row of glyph cells, one byte per texel (255 = ink). Text is drawn at an integer scale
//! so the glyphs stay crisp.

use crate::error::{Error, Result};

/// The font file, embedded so the renderer needs nothing at run time.
pub const FONT_TEXT: &str = include_str!("../../assets/fonts/brickgrasp-5x9.txt");

/// First and last code point the font covers (printable ASCII).
const FIRST: u32 = 0x20;
const LAST: u32 = 0x7e;

/// A parsed bitmap font: glyphs side by side in one atlas row.
#[derive(Clone, Debug)]
pub struct BitmapFont {
    /// Glyph width and height, texels.
    pub glyph_w: u32,
    pub glyph_h: u32,
    /// Atlas size, texels: `glyph_w * count` by `glyph_h`.
    pub atlas_w: u32,
    pub atlas_h: u32,
    /// Row-major coverage, 0 or 255.
    pub atlas: Vec<u8>,
}

impl BitmapFont {
    /// The shipped font.
    pub fn builtin() -> Result<Self> {
        Self::parse(FONT_TEXT)
    }

    /// Parse the text format: `size W H`, then for every code point from U+0020 to
    /// U+007E a `glyph U+XXXX` line followed by H rows of W cells (`#` ink, `.` blank).
    /// Lines starting with `#` and blank lines outside a glyph are ignored.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |line: usize, why: String| Error::Render(format!("font line {line}: {why}"));
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with("# "));
        let (n, size) = lines
            .next()
            .ok_or_else(|| Error::Render("font file is empty".into()))?;
        let dims: Vec<u32> = size
            .strip_prefix("size ")
            .map(|s| {
                s.split_whitespace()
                    .filter_map(|v| v.parse().ok())
                    .collect()
            })
            .unwrap_or_default();
        let [w, h] = dims[..] else {
            return Err(bad(n, format!("expected `size W H`, got `{size}`")));
        };
        if w == 0 || h == 0 || w > 64 || h > 64 {
            return Err(bad(n, format!("glyph size {w}x{h} is out of range 1..=64")));
        }
        let count = LAST - FIRST + 1;
        let atlas_w = w * count;
        let mut atlas = vec![0u8; (atlas_w * h) as usize];
        for expect in FIRST..=LAST {
            let (n, head) = lines
                .next()
                .ok_or_else(|| Error::Render(format!("font ends before glyph U+{expect:04X}")))?;
            let code = head
                .strip_prefix("glyph U+")
                .and_then(|c| u32::from_str_radix(c, 16).ok())
                .ok_or_else(|| bad(n, format!("expected `glyph U+{expect:04X}`, got `{head}`")))?;
            if code != expect {
                return Err(bad(
                    n,
                    format!("expected glyph U+{expect:04X}, got U+{code:04X}"),
                ));
            }
            for row in 0..h {
                let (n, cells) = lines
                    .next()
                    .ok_or_else(|| Error::Render(format!("font ends inside glyph U+{code:04X}")))?;
                if cells.len() != w as usize {
                    return Err(bad(n, format!("glyph row `{cells}` is not {w} cells wide")));
                }
                for (col, c) in cells.bytes().enumerate() {
                    let ink = match c {
                        b'#' => 255,
                        b'.' => 0,
                        other => {
                            return Err(bad(n, format!("unexpected cell `{}`", other as char)))
                        }
                    };
                    let x = (code - FIRST) * w + col as u32;
                    atlas[(row * atlas_w + x) as usize] = ink;
                }
            }
        }
        if let Some((n, extra)) = lines.next() {
            return Err(bad(
                n,
                format!("unexpected text after the last glyph: `{extra}`"),
            ));
        }
        Ok(BitmapFont {
            glyph_w: w,
            glyph_h: h,
            atlas_w,
            atlas_h: h,
            atlas,
        })
    }

    /// Atlas x of the glyph for `c`; characters outside the font draw as `?`.
    pub fn glyph_x(&self, c: char) -> u32 {
        let code = c as u32;
        let code = if (FIRST..=LAST).contains(&code) {
            code
        } else {
            '?' as u32
        };
        (code - FIRST) * self.glyph_w
    }

    /// Horizontal advance per character, texels (one blank column between glyphs).
    pub fn advance(&self) -> u32 {
        self.glyph_w + 1
    }
}

/// One vertex of the text overlay: position in clip space, atlas texel coordinate
/// (x < 0 means a solid fill), colour (linear RGB + alpha).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TextVertex {
    pub pos: [f32; 2],
    pub uv: [f32; 2],
    pub color: [f32; 4],
}

/// A run of characters with one colour.
pub struct Span<'a> {
    pub text: &'a str,
    pub color: [f32; 4],
}

/// Integer text scale for a frame size: the caption (about 52 characters) fits the width
/// and the text grows with the height.
pub fn text_scale(width: u32, height: u32) -> u32 {
    (width / 312).min(height / 200).max(1)
}

/// Triangles for a caption line in the top-left corner on a translucent dark panel.
pub fn layout_line(
    font: &BitmapFont,
    spans: &[Span<'_>],
    width: u32,
    height: u32,
) -> Vec<TextVertex> {
    let s = text_scale(width, height) as f32;
    layout_line_at(font, spans, width, height, (4.0 * s, 4.0 * s))
}

/// Two triangles filling the pixel rectangle `x0..x1`, `y0..y1` (y down) of a
/// `width` x `height` image with `color`.
pub fn solid_rect(
    (x0, y0, x1, y1): (f32, f32, f32, f32),
    color: [f32; 4],
    width: u32,
    height: u32,
) -> [TextVertex; 6] {
    let (w, h) = (width as f32, height as f32);
    let v = |x: f32, y: f32| TextVertex {
        pos: [x / w * 2.0 - 1.0, 1.0 - y / h * 2.0],
        uv: [-1.0, -1.0],
        color,
    };
    let (a, b, c, d) = (v(x0, y0), v(x1, y0), v(x1, y1), v(x0, y1));
    [a, b, c, a, c, d]
}

/// [`layout_line`] with the panel's top-left corner at `origin` (pixels, y down).
pub fn layout_line_at(
    font: &BitmapFont,
    spans: &[Span<'_>],
    width: u32,
    height: u32,
    origin: (f32, f32),
) -> Vec<TextVertex> {
    let s = text_scale(width, height) as f32;
    let chars: usize = spans.iter().map(|sp| sp.text.chars().count()).sum();
    let trimmed = spans
        .iter()
        .map(|sp| sp.text)
        .collect::<String>()
        .trim_end()
        .chars()
        .count();
    let mut out = Vec::with_capacity((chars + 1) * 6);
    if trimmed == 0 {
        return out;
    }
    let pad = 3.0 * s;
    let adv = font.advance() as f32 * s;
    let gh = font.glyph_h as f32 * s;
    let (w, h) = (width as f32, height as f32);
    // Pixel rectangle -> two triangles in clip space (y up).
    let mut quad = |x0: f32,
                    y0: f32,
                    x1: f32,
                    y1: f32,
                    u0: f32,
                    v0: f32,
                    u1: f32,
                    v1: f32,
                    color: [f32; 4]| {
        let cx = |x: f32| x / w * 2.0 - 1.0;
        let cy = |y: f32| 1.0 - y / h * 2.0;
        let v = |x: f32, y: f32, u: f32, t: f32| TextVertex {
            pos: [cx(x), cy(y)],
            uv: [u, t],
            color,
        };
        let (a, b, c, d) = (
            v(x0, y0, u0, v0),
            v(x1, y0, u1, v0),
            v(x1, y1, u1, v1),
            v(x0, y1, u0, v1),
        );
        out.extend_from_slice(&[a, b, c, a, c, d]);
    };
    let panel_w = trimmed as f32 * adv - s + 2.0 * pad;
    let (ox, oy) = origin;
    quad(
        ox,
        oy,
        ox + panel_w,
        oy + gh + 2.0 * pad,
        -1.0,
        -1.0,
        -1.0,
        -1.0,
        [0.0, 0.0, 0.0, 0.55],
    );
    let mut x = ox + pad;
    let y = oy + pad;
    for sp in spans {
        for c in sp.text.chars() {
            if c != ' ' {
                let u = font.glyph_x(c) as f32;
                quad(
                    x,
                    y,
                    x + font.glyph_w as f32 * s,
                    y + gh,
                    u,
                    0.0,
                    u + font.glyph_w as f32,
                    font.glyph_h as f32,
                    sp.color,
                );
            }
            x += adv;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_font_parses_and_has_ink_where_expected() {
        let f = BitmapFont::builtin().expect("font");
        assert_eq!((f.glyph_w, f.glyph_h), (5, 9));
        let ink = |c: char| -> usize {
            let x0 = f.glyph_x(c);
            (0..f.glyph_h)
                .flat_map(|y| (x0..x0 + f.glyph_w).map(move |x| (x, y)))
                .filter(|&(x, y)| f.atlas[(y * f.atlas_w + x) as usize] > 0)
                .count()
        };
        assert_eq!(ink(' '), 0);
        for c in ('!'..='~').filter(|c| *c != ' ') {
            assert!(ink(c) > 0, "glyph {c:?} is blank");
        }
        // Distinct glyphs for characters the caption uses.
        let bits = |c: char| -> Vec<u8> {
            let x0 = f.glyph_x(c) as usize;
            (0..f.glyph_h as usize)
                .flat_map(|y| f.atlas[y * f.atlas_w as usize + x0..][..5].to_vec())
                .collect()
        };
        let caption = "0123456789.-stepdiamrogSUCE";
        for (i, a) in caption.chars().enumerate() {
            for b in caption.chars().skip(i + 1) {
                assert_ne!(bits(a), bits(b), "{a:?} and {b:?} look the same");
            }
        }
    }

    #[test]
    fn malformed_font_files_are_rejected_with_the_line() {
        let err = BitmapFont::parse("size 5\n")
            .expect_err("bad size")
            .to_string();
        assert!(err.contains("line 1"), "{err}");
        let err = BitmapFont::parse("size 2 1\nglyph U+0021\n..\n")
            .expect_err("wrong order")
            .to_string();
        assert!(err.contains("U+0020"), "{err}");
        let err = BitmapFont::parse("size 2 1\nglyph U+0020\n.x\n")
            .expect_err("bad cell")
            .to_string();
        assert!(err.contains("line 3"), "{err}");
    }

    #[test]
    fn layout_places_panel_and_one_quad_per_visible_char() {
        let f = BitmapFont::builtin().expect("font");
        let spans = [Span {
            text: "ab c",
            color: [1.0; 4],
        }];
        let v = layout_line(&f, &spans, 640, 480);
        // Panel + three glyphs.
        assert_eq!(v.len(), 4 * 6);
        assert!(v
            .iter()
            .all(|p| p.pos[0] >= -1.0 && p.pos[0] <= 1.0 && p.pos[1] <= 1.0));
        assert!(layout_line(
            &f,
            &[Span {
                text: "   ",
                color: [1.0; 4]
            }],
            640,
            480
        )
        .is_empty());
        assert_eq!(text_scale(160, 120), 1);
        assert_eq!(text_scale(640, 480), 2);
        assert_eq!(text_scale(1280, 720), 3);
    }
}
