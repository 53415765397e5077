//! Reference images (PNG or JPEG) to sketch over: decoded with limits, so a huge or broken file
//! is an error message and never a crash or an out-of-memory, and downscaled to the GPU's
//! texture limit. [`Reference`] holds the image shown and the one loading.

use crate::background::{FileLoad, POLL_INTERVAL, Poll};
use crate::canvas::ReferenceImage;
use egui::ColorImage;
use std::path::{Path, PathBuf};

/// Largest file read, bytes.
pub const MAX_FILE_BYTES: u64 = 256 * 1024 * 1024;
/// Largest decoded side, pixels.
pub const MAX_DECODED_SIDE_PX: u32 = 30_000;
/// Most memory the decoder may allocate, bytes.
pub const MAX_DECODE_ALLOC_BYTES: u64 = 1024 * 1024 * 1024;
/// The longest side kept, pixels, even on GPUs that allow more (a reference needs no more).
pub const MAX_KEPT_SIDE_PX: u32 = 4096;

/// The file extensions offered for reference images.
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg"];

/// Reads and decodes an image file, downscaled so that neither side exceeds `max_side_px`.
pub fn load_reference_image(path: &Path, max_side_px: usize) -> Result<ColorImage, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{}: {} MB is larger than the {} MB limit",
            path.display(),
            meta.len() / (1024 * 1024),
            MAX_FILE_BYTES / (1024 * 1024)
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    decode_reference_image(&bytes, max_side_px).map_err(|e| format!("{}: {e}", path.display()))
}

/// Decodes PNG or JPEG bytes with limits, downscaled to at most `max_side_px` a side.
pub fn decode_reference_image(bytes: &[u8], max_side_px: usize) -> Result<ColorImage, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    match reader.format() {
        Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => {}
        Some(other) => {
            return Err(format!(
                "{other:?} images are not supported; use PNG or JPEG"
            ));
        }
        None => return Err("not a PNG or JPEG image".to_owned()),
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_DECODED_SIDE_PX);
    limits.max_image_height = Some(MAX_DECODED_SIDE_PX);
    limits.max_alloc = Some(MAX_DECODE_ALLOC_BYTES);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| e.to_string())?;
    let max_side = u32::try_from(max_side_px)
        .unwrap_or(u32::MAX)
        .clamp(1, MAX_KEPT_SIDE_PX);
    let fitted = if decoded.width() > max_side || decoded.height() > max_side {
        decoded.resize(max_side, max_side, image::imageops::FilterType::Triangle)
    } else {
        decoded
    };
    let rgba = fitted.to_rgba8();
    let size = [rgba.width() as usize, rgba.height() as usize];
    Ok(ColorImage::from_rgba_unmultiplied(size, rgba.as_raw()))
}

/// The reference image under the sketch: the one shown, and one being read in the background.
#[derive(Default)]
pub struct Reference {
    shown: Option<ReferenceImage>,
    loading: Option<FileLoad<ColorImage>>,
}

impl Reference {
    /// Starts reading `path` in the background, downscaled to `max_side_px` (the GPU's limit);
    /// the image shown stays until it is ready. The error is the thread's failure to start.
    pub fn open(&mut self, path: PathBuf, max_side_px: usize) -> std::io::Result<()> {
        self.loading = Some(FileLoad::spawn("kamae-image-loader", path, move |path| {
            load_reference_image(path, max_side_px)
        })?);
        Ok(())
    }

    /// Shows the image once read. Returns why a load failed, if it did this frame.
    #[must_use]
    pub fn poll(&mut self, ctx: &egui::Context) -> Option<String> {
        let load = self.loading.as_ref()?;
        match load.task.poll() {
            Poll::Ready(Ok(image)) => {
                let path = load.path.clone();
                let texture =
                    ctx.load_texture("reference-image", image, egui::TextureOptions::LINEAR);
                self.shown = Some(ReferenceImage::new(texture, path));
                self.loading = None;
                ctx.request_repaint();
                None
            }
            Poll::Ready(Err(e)) => {
                self.loading = None;
                ctx.request_repaint();
                Some(e)
            }
            Poll::Pending => {
                ctx.request_repaint_after(POLL_INTERVAL);
                None
            }
            Poll::Lost => {
                self.loading = None;
                None
            }
        }
    }

    /// The image shown, if any.
    pub fn shown(&self) -> Option<&ReferenceImage> {
        self.shown.as_ref()
    }

    /// The file of the image shown, if any.
    pub fn path(&self) -> Option<&Path> {
        self.shown.as_ref().map(|r| r.path.as_path())
    }

    /// The image to restore next time: the one shown, else the one loading.
    pub fn wanted_path(&self) -> Option<PathBuf> {
        self.path()
            .map(Path::to_path_buf)
            .or_else(|| self.loading.as_ref().map(|load| load.path.clone()))
    }

    /// Hides the image shown.
    pub fn hide(&mut self) {
        self.shown = None;
    }

    /// True while an image is being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn png(width: u32, height: u32) -> Vec<u8> {
        let img = image::RgbaImage::from_pixel(width, height, image::Rgba([10, 20, 30, 255]));
        let mut bytes = Vec::new();
        image::DynamicImage::ImageRgba8(img)
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        bytes
    }

    #[test]
    fn large_images_are_downscaled_and_broken_ones_are_errors() {
        let image = decode_reference_image(&png(300, 150), 100).unwrap();
        assert_eq!(image.size, [100, 50]);
        let image = decode_reference_image(&png(30, 20), 100).unwrap();
        assert_eq!(image.size, [30, 20]);
        assert!(decode_reference_image(b"not an image", 100).is_err());
        let mut truncated = png(64, 64);
        truncated.truncate(truncated.len() / 2);
        assert!(decode_reference_image(&truncated, 100).is_err());
        assert!(load_reference_image(Path::new("/nonexistent/kamae.png"), 100).is_err());
    }

    /// A small PNG whose header claims `width` x `height` (the IHDR chunk patched, its CRC
    /// recomputed): a decompression bomb must be refused from its header, before allocating.
    fn png_claiming(width: u32, height: u32) -> Vec<u8> {
        fn crc32(bytes: &[u8]) -> u32 {
            let mut crc = !0u32;
            for &b in bytes {
                crc ^= u32::from(b);
                for _ in 0..8 {
                    crc = if crc & 1 != 0 {
                        (crc >> 1) ^ 0xedb8_8320
                    } else {
                        crc >> 1
                    };
                }
            }
            !crc
        }
        let mut bytes = png(2, 2);
        // Signature (8), IHDR length (4) and type (4), then width and height.
        assert_eq!(&bytes[12..16], b"IHDR");
        bytes[16..20].copy_from_slice(&width.to_be_bytes());
        bytes[20..24].copy_from_slice(&height.to_be_bytes());
        let crc = crc32(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        bytes
    }

    #[test]
    fn decompression_bombs_are_refused_from_their_header() {
        // Within the side limit, but 2.5 GB of pixels: over the allocation limit.
        let error = decode_reference_image(&png_claiming(25_000, 25_000), 100).unwrap_err();
        assert!(error.to_lowercase().contains("limit"), "{error}");
        // Over the side limit.
        let error = decode_reference_image(&png_claiming(100_000, 10), 100).unwrap_err();
        assert!(error.to_lowercase().contains("limit"), "{error}");
        // The patching itself is sound: a claim the data can meet decodes.
        assert_eq!(
            decode_reference_image(&png_claiming(2, 2), 100)
                .unwrap()
                .size,
            [2, 2]
        );
    }
}
