//! Still images (PNG via `image`) and clips (H.264 via the bundled OpenH264 source,
//! muxed into MP4 by `muxide`): no external programs, nothing downloaded.

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use image::ImageEncoder;
use openh264::encoder::{
    Encoder, EncoderConfig, FrameRate, IntraFramePeriod, RateControlMode, UsageType,
};
use openh264::formats::{RgbaSliceU8, YUVBuffer};
use openh264::OpenH264API;
use std::path::{Path, PathBuf};

/// Write `img` as a PNG, atomically.
pub fn write_png(path: &Path, img: &image::RgbaImage) -> Result<()> {
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| Error::Encode(format!("PNG {}: {e}", path.display())))?;
    write_atomic(path, &bytes)
}

/// What an encoder wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodeSummary {
    pub path: PathBuf,
    pub frames: usize,
    pub bytes: u64,
    /// Duration of the clip, seconds (frames / fps).
    pub duration_s: f64,
}

/// Collects RGBA frames, encodes them as H.264 and writes an MP4 on [`Mp4Encoder::finish`].
///
/// The file appears only when `finish` succeeds (it is written atomically), so an
/// interrupted render leaves no broken clip behind.
pub struct Mp4Encoder {
    path: PathBuf,
    width: u32,
    height: u32,
    fps: f64,
    encoder: Encoder,
    muxer: muxide::api::Muxer<Vec<u8>>,
    yuv: YUVBuffer,
    frames: usize,
}

/// The smallest side of a clip, pixels.
pub const MIN_SIDE: u32 = 16;
/// The largest clip, pixels (long side, short side): either orientation.
pub const MAX_SIZE: (u32, u32) = (3840, 2160);

impl Mp4Encoder {
    /// Prepare a `width` x `height` clip at `fps` frames per second, to be written to `path`.
    /// H.264 needs even sizes: odd ones are an error.
    pub fn new(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(Error::InvalidArgument {
                name: "size",
                reason: format!("{width}x{height}: H.264 needs an even, non-zero width and height"),
            });
        }
        // OpenH264's own bounds, checked before any frame is rendered (it would refuse
        // only at the first frame, with a library message).
        let (long, short) = (width.max(height), width.min(height));
        if short < MIN_SIDE || long > MAX_SIZE.0 || short > MAX_SIZE.1 {
            return Err(Error::InvalidArgument {
                name: "size",
                reason: format!(
                    "{width}x{height}: the H.264 encoder takes {MIN_SIDE} to {} pixels a side, at most {}x{} (or {}x{})",
                    MAX_SIZE.0, MAX_SIZE.0, MAX_SIZE.1, MAX_SIZE.1, MAX_SIZE.0
                ),
            });
        }
        if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
            return Err(Error::InvalidArgument {
                name: "fps",
                reason: format!("{fps} is not in (0, 240] frames per second"),
            });
        }
        let config = EncoderConfig::new()
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            // Constant quantiser: OpenH264's rate control needs frame skipping, and a
            // skipped frame would drop out of the clip and shorten it. Flat synthetic
            // scenes stay small anyway (about 40 kB per second at 640x480).
            .rate_control_mode(RateControlMode::Off)
            .skip_frames(false)
            // The camera-video preset smears flecks of moving edges into flat
            // background; the screen-content one keeps rendered frames clean.
            .usage_type(UsageType::ScreenContentRealTime)
            // Neither is supported for screen content (OpenH264 would warn).
            .adaptive_quantization(false)
            .background_detection(false)
            // A key frame every two seconds keeps seeking quick.
            .intra_frame_period(IntraFramePeriod::from_num_frames(
                (fps * 2.0).round().max(1.0) as u32,
            ))
            // One thread: output does not depend on scheduling.
            .num_threads(1);
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| Error::Encode(format!("starting H.264 encoder: {e}")))?;
        let muxer = muxide::api::MuxerBuilder::new(Vec::new())
            .video(muxide::api::VideoCodec::H264, width, height, fps)
            .build()
            .map_err(|e| Error::Encode(format!("starting MP4 muxer: {e}")))?;
        Ok(Mp4Encoder {
            path: path.to_path_buf(),
            width,
            height,
            fps,
            encoder,
            muxer,
            yuv: YUVBuffer::new(width as usize, height as usize),
            frames: 0,
        })
    }

    /// Encode one frame (must have the clip's size).
    pub fn push(&mut self, img: &image::RgbaImage) -> Result<()> {
        if img.dimensions() != (self.width, self.height) {
            return Err(Error::InvalidArgument {
                name: "frame",
                reason: format!(
                    "{}x{} image pushed to a {}x{} clip",
                    img.width(),
                    img.height(),
                    self.width,
                    self.height
                ),
            });
        }
        self.yuv.read_rgba8(RgbaSliceU8::new(
            img.as_raw(),
            (self.width as usize, self.height as usize),
        ));
        let stream = self
            .encoder
            .encode(&self.yuv)
            .map_err(|e| Error::Encode(format!("H.264 frame {}: {e}", self.frames)))?;
        let keyframe = matches!(
            stream.frame_type(),
            openh264::encoder::FrameType::IDR | openh264::encoder::FrameType::I
        );
        let data = stream.to_vec();
        let pts = self.frames as f64 / self.fps;
        self.muxer
            .write_video(pts, &data, keyframe)
            .map_err(|e| Error::Encode(format!("MP4 frame {}: {e}", self.frames)))?;
        self.frames += 1;
        Ok(())
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Finish the MP4 and write it. Errors if no frame was pushed.
    pub fn finish(self) -> Result<EncodeSummary> {
        if self.frames == 0 {
            return Err(Error::Encode(format!(
                "{}: no frames to write",
                self.path.display()
            )));
        }
        let Mp4Encoder {
            path,
            mut muxer,
            frames,
            fps,
            ..
        } = self;
        muxer
            .finish_in_place()
            .map_err(|e| Error::Encode(format!("finishing MP4 {}: {e}", path.display())))?;
        let bytes = muxer.into_writer();
        write_atomic(&path, &bytes)?;
        Ok(EncodeSummary {
            path,
            frames,
            bytes: bytes.len() as u64,
            duration_s: frames as f64 / fps,
        })
    }
}
