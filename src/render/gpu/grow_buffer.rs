//! A vertex buffer that grows to fit.

/// A vertex buffer that grows to fit.
pub(super) struct GrowBuffer {
    pub(super) buf: wgpu::Buffer,
    cap: u64,
    label: &'static str,
}

impl GrowBuffer {
    pub(super) fn new(device: &wgpu::Device, label: &'static str, cap: u64) -> Self {
        let buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: cap,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        GrowBuffer { buf, cap, label }
    }

    pub(super) fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        let need = bytes.len() as u64;
        if need > self.cap {
            *self = GrowBuffer::new(device, self.label, need.next_power_of_two());
        }
        if need > 0 {
            queue.write_buffer(&self.buf, 0, bytes);
        }
    }
}
