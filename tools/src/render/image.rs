//! An 8-bit RGB image and its PNG encoding.

use std::path::Path;

/// An 8-bit RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` pixels, row-major.
    pub pixels: Vec<[u8; 3]>,
}

impl RgbImage {
    /// An image filled with `color`.
    pub fn new(width: u32, height: u32, color: [u8; 3]) -> Self {
        Self {
            width,
            height,
            pixels: vec![color; width as usize * height as usize],
        }
    }
    /// The pixel at column `x`, row `y`.
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }
}

/// Writes `img` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, img: &RgbImage) -> anyhow::Result<()> {
    let data: Vec<u8> = img.pixels.iter().flatten().copied().collect();
    write_rgb_png(path, img.width, img.height, &data)
}

/// Writes `width × height` packed 8-bit RGB pixels (`rgb`, rows top to bottom) as a PNG: the
/// one PNG writer of the tools (renders and plots).
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header()?;
    w.write_image_data(rgb)?;
    w.finish()?;
    Ok(())
}

/// Reads an 8-bit RGB or RGBA PNG (alpha dropped).
pub fn read_png(path: &Path) -> anyhow::Result<RgbImage> {
    let f = std::fs::File::open(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(f)).read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf)?;
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => anyhow::bail!("{}: unsupported PNG colour type {other:?}", path.display()),
    };
    if info.bit_depth != png::BitDepth::Eight {
        anyhow::bail!("{}: only 8-bit PNGs are supported", path.display());
    }
    let pixels = buf[..info.buffer_size()]
        .chunks_exact(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Ok(RgbImage {
        width: info.width,
        height: info.height,
        pixels,
    })
}
