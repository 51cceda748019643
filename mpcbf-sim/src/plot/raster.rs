//! PNG output: the SVG figures rasterized by resvg, in pure Rust, with a
//! font shipped in this crate (`fonts/DejaVuSans-subset.ttf`), so a PNG
//! looks the same on every machine and needs no system fonts, no
//! ImageMagick and no librsvg.
//!
//! The font is DejaVu Sans cut to the characters figures use (Latin-1,
//! Greek, combining marks, punctuation, sub- and superscripts, arrows,
//! mathematical and technical symbols; 150 kB instead of 760 kB). Every
//! generic family (`sans-serif`, …) resolves to it. A character outside it
//! is not drawn; [`Raster::missing`] names such characters, and the
//! figures test requires there be none.

use std::sync::Arc;

use resvg::{tiny_skia, usvg};
use usvg::fontdb;

/// DejaVu Sans, subset (license: `fonts/LICENSE`).
const FONT: &[u8] = include_bytes!("../../fonts/DejaVuSans-subset.ttf");

/// The pixels per SVG unit PNGs are drawn at: twice the SVG's size, sharp
/// on high-density screens and in slides.
pub const SCALE: f32 = 2.0;

/// A rasterized figure, with what a test needs to check it as a reader
/// sees it.
pub struct Raster {
    /// The PNG file's bytes.
    pub png: Vec<u8>,
    /// Width and height in pixels.
    pub size: (u32, u32),
    /// Each text element's string and the box of its ink as set in the
    /// shipped font, `(left, top, right, bottom)` in the SVG's units.
    pub text_boxes: Vec<(String, [f64; 4])>,
    /// Characters of the figure's text the font does not have.
    pub missing: Vec<char>,
    /// The RGBA pixels, row by row.
    pub pixels: Vec<u8>,
}

/// Why a figure could not be rasterized.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// The SVG did not parse (a bug in the figure code).
    #[error("the figure's SVG does not parse: {0}")]
    Parse(String),
    /// The figure has no area, or is too large to allocate.
    #[error("the figure's size {0}×{1} cannot be rasterized")]
    Size(f32, f32),
    /// The PNG encoder failed.
    #[error("cannot encode the PNG: {0}")]
    Encode(String),
}

/// The font database: the shipped font as every generic family.
fn fonts() -> fontdb::Database {
    let mut db = fontdb::Database::new();
    db.load_font_data(FONT.to_vec());
    let family = "DejaVu Sans";
    db.set_serif_family(family);
    db.set_sans_serif_family(family);
    db.set_monospace_family(family);
    db.set_cursive_family(family);
    db.set_fantasy_family(family);
    db
}

/// Rasterizes an SVG document at [`SCALE`] on a white background.
pub fn rasterize(svg: &str) -> Result<Raster, RasterError> {
    let resolver = usvg::FontdbResolver::new(|| Arc::new(fonts()));
    let resolvers = usvg::Resolvers {
        font: &resolver,
        ..Default::default()
    };
    let opt = usvg::Options {
        font_family: "DejaVu Sans".to_string(),
        ..Default::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt, &resolvers)
        .map_err(|e| RasterError::Parse(e.to_string()))?;
    let size = tree.size();
    let (w, h) = (
        (size.width() * SCALE).ceil() as u32,
        (size.height() * SCALE).ceil() as u32,
    );
    let mut pixmap =
        tiny_skia::Pixmap::new(w, h).ok_or(RasterError::Size(size.width(), size.height()))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(SCALE, SCALE),
        &mut pixmap.as_mut(),
    );
    let png = pixmap
        .encode_png()
        .map_err(|e| RasterError::Encode(e.to_string()))?;
    let mut text_boxes = Vec::new();
    let mut missing = Vec::new();
    collect_text(tree.root(), &mut text_boxes, &mut missing);
    missing.sort_unstable();
    missing.dedup();
    Ok(Raster {
        png,
        size: (w, h),
        text_boxes,
        missing,
        pixels: pixmap.data().to_vec(),
    })
}

/// Every text node under `group`, with its laid-out box, and the
/// characters laid out as the font's missing glyph (glyph 0).
fn collect_text(group: &usvg::Group, out: &mut Vec<(String, [f64; 4])>, missing: &mut Vec<char>) {
    for node in group.children() {
        match node {
            usvg::Node::Group(g) => collect_text(g, out, missing),
            usvg::Node::Text(t) => {
                for span in t.layouted() {
                    for g in &span.positioned_glyphs {
                        if g.id.0 == 0 {
                            missing.extend(g.text.chars().filter(|c| !c.is_whitespace()));
                        }
                    }
                }
                let s: String = t.chunks().iter().map(|c| c.text()).collect();
                // The glyphs' ink, which is what overprints on the page
                // (the layout box adds the font's whole ascent and descent).
                if let Some(b) = t.flattened().abs_bounding_box() {
                    out.push((
                        s,
                        [
                            f64::from(b.left()),
                            f64::from(b.top()),
                            f64::from(b.right()),
                            f64::from(b.bottom()),
                        ],
                    ));
                }
            }
            _ => {}
        }
    }
}
