//! Reading a written figure back, for the tests that prove a plot shows something: a PNG that
//! decodes, is not one colour, and carries the trace and marker colours it should.

use image::RgbImage;
use std::collections::HashMap;
use std::path::Path;

/// What a figure's pixels contain.
pub struct PngFacts {
    pub width: u32,
    pub height: u32,
    pub image: RgbImage,
    /// Pixel count per exact colour.
    pub colours: HashMap<[u8; 3], u64>,
}

impl PngFacts {
    /// Pixels of exactly this colour (anti-aliased edges blend, so the core of a line counts).
    pub fn count(&self, rgb: (u8, u8, u8)) -> u64 {
        self.colours
            .get(&[rgb.0, rgb.1, rgb.2])
            .copied()
            .unwrap_or(0)
    }

    /// Pixels of this colour inside the columns `x0..x1` (a region of the figure).
    pub fn count_in_columns(&self, rgb: (u8, u8, u8), x0: u32, x1: u32) -> u64 {
        let want = image::Rgb([rgb.0, rgb.1, rgb.2]);
        (x0..x1.min(self.width))
            .flat_map(|x| (0..self.height).map(move |y| (x, y)))
            .filter(|&(x, y)| *self.image.get_pixel(x, y) == want)
            .count() as u64
    }

    /// Colours that cover at least `min_pixels`: the figure's visible palette.
    pub fn distinct_colours(&self, min_pixels: u64) -> usize {
        self.colours.values().filter(|&&n| n >= min_pixels).count()
    }
}

/// Decode a PNG figure; an error names the file.
pub fn read(path: &Path) -> Result<PngFacts, String> {
    let image = image::open(path)
        .map_err(|e| format!("{}: not a readable PNG: {e}", path.display()))?
        .to_rgb8();
    let mut colours = HashMap::new();
    for p in image.pixels() {
        *colours.entry(p.0).or_default() += 1;
    }
    Ok(PngFacts {
        width: image.width(),
        height: image.height(),
        image,
        colours,
    })
}
