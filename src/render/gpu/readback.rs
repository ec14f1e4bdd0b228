//! A mappable buffer that one image is copied into and read back from, rows padded to
//! the 256 bytes a texture-to-buffer copy needs.

use crate::error::{Error, Result};

/// Where the mapping's result arrives.
type MapResult = std::sync::mpsc::Receiver<std::result::Result<(), wgpu::BufferAsyncError>>;

/// Read-back of `width` x `height` images of `texel` bytes a pixel.
pub(super) struct ReadBack {
    buffer: wgpu::Buffer,
    /// Bytes per row in the buffer (a multiple of 256).
    padded_row: u32,
    /// Bytes per row of the image.
    row: u32,
    width: u32,
    height: u32,
    /// The pending mapping's result, between [`ReadBack::request`] and
    /// [`ReadBack::collect`] (in a mutex only so that a renderer is `Sync`).
    mapped: Option<std::sync::Mutex<MapResult>>,
}

impl ReadBack {
    pub(super) fn new(
        device: &wgpu::Device,
        label: &str,
        (width, height): (u32, u32),
        texel: u32,
    ) -> ReadBack {
        let row = width * texel;
        let padded_row =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ReadBack {
            buffer,
            padded_row,
            row,
            width,
            height,
            mapped: None,
        }
    }

    /// Copy the whole of `texture` (the image's size) into the buffer.
    pub(super) fn copy_from(&self, enc: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) {
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Wait for the copy, map the buffer and return the image's rows, unpadded.
    pub(super) fn read(&mut self, device: &wgpu::Device) -> Result<Vec<u8>> {
        self.request();
        self.collect(device, None)
    }

    /// Ask for the buffer to be mapped once the copy submitted last into it is done
    /// (it is not waited for here: the next frame can be drawn meanwhile).
    pub(super) fn request(&mut self) {
        let (tx, rx) = std::sync::mpsc::channel();
        self.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                // The receiver is kept until `collect`; a send failure cannot happen.
                let _ = tx.send(r);
            });
        self.mapped = Some(std::sync::Mutex::new(rx));
    }

    /// Wait for submission `index` (all submitted work when `None`) and the mapping
    /// [`ReadBack::request`] asked for, and return the image's rows, unpadded.
    pub(super) fn collect(
        &mut self,
        device: &wgpu::Device,
        index: Option<wgpu::SubmissionIndex>,
    ) -> Result<Vec<u8>> {
        let rx = self
            .mapped
            .take()
            .ok_or_else(|| Error::Render("read-back collected without a request".into()))?
            .into_inner()
            .map_err(|_| Error::Render("read-back lock poisoned".into()))?;
        device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .map_err(|e| Error::Render(format!("waiting for the image: {e}")))?;
        let mapped = match rx.try_recv() {
            Ok(r) => r,
            // The mapping is not through with that submission: wait for everything.
            Err(_) => {
                device
                    .poll(wgpu::PollType::wait_indefinitely())
                    .map_err(|e| Error::Render(format!("waiting for the image: {e}")))?;
                rx.recv()
                    .map_err(|_| Error::Render("read-back callback never ran".into()))?
            }
        };
        mapped.map_err(|e| Error::Render(format!("mapping the read-back buffer: {e}")))?;
        let slice = self.buffer.slice(..);
        let mut out = Vec::with_capacity((self.row * self.height) as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| Error::Render(format!("reading the mapped image: {e}")))?;
            if self.padded_row == self.row {
                out.extend_from_slice(&data[..(self.row * self.height) as usize]);
            } else {
                for y in 0..self.height as usize {
                    let start = y * self.padded_row as usize;
                    out.extend_from_slice(&data[start..start + self.row as usize]);
                }
            }
        }
        self.buffer.unmap();
        Ok(out)
    }
}
