//! One graphics adapter, its device and queue, opened once and shared by every renderer
//! drawn from it (the colour renderer and the depth camera of one sensor).

use crate::error::{Error, Result};

/// The graphics adapter a renderer runs on, as wgpu reports it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AdapterSummary {
    pub name: String,
    /// "vulkan", "gl", "metal", "dx12", ...
    pub backend: String,
    /// "cpu", "discrete_gpu", "integrated_gpu", ...
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}, {}; driver {} {})",
            self.name, self.backend, self.device_type, self.driver, self.driver_info
        )
    }
}

/// An open graphics device: what every off-screen renderer draws with. Share it (in an
/// `Arc`) between the renderers of one caller so that the adapter is probed once.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    summary: AdapterSummary,
    device_type: wgpu::DeviceType,
}

impl GpuContext {
    /// Open a graphics adapter and a device on it.
    ///
    /// Picks a GPU when there is one, otherwise Mesa's software rasterisers (lavapipe
    /// Vulkan or llvmpipe GL). `WGPU_BACKEND=vulkan|gl` restricts the choice.
    pub fn new() -> Result<GpuContext> {
        pollster::block_on(Self::new_async())
    }

    async fn new_async() -> Result<GpuContext> {
        let adapter = probe_adapter()?;
        let info = adapter.get_info();
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: info.backend.to_string(),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        };
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("brickgrasp renderer"),
                required_limits: adapter.limits(),
                ..Default::default()
            })
            .await
            .map_err(|e| Error::Render(format!("cannot open device on {summary}: {e}")))?;
        Ok(GpuContext {
            device,
            queue,
            summary,
            device_type: info.device_type,
        })
    }

    /// The adapter in use: name, backend, device type, driver, driver info.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.summary
    }

    pub(super) fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub(super) fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// CPU (a software rasteriser), discrete or integrated GPU, ...
    pub(super) fn device_type(&self) -> wgpu::DeviceType {
        self.device_type
    }

    /// An error unless `width` x `height` images fit this device's textures.
    pub(super) fn check_image_size(&self, width: u32, height: u32) -> Result<()> {
        check_nonzero_size(width, height)?;
        let max = self.device.limits().max_texture_dimension_2d;
        if width > max || height > max {
            return Err(Error::InvalidArgument {
                name: "size",
                reason: format!("{width}x{height} exceeds this adapter's limit of {max} pixels"),
            });
        }
        Ok(())
    }

    /// Run `build` under a validation scope; an error names `what` and the adapter.
    pub(super) fn validated<T>(&self, what: &str, build: impl FnOnce() -> T) -> Result<T> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let built = build();
        match pollster::block_on(scope.pop()) {
            Some(e) => Err(Error::Render(format!("{what} on {}: {e}", self.summary))),
            None => Ok(built),
        }
    }

    /// Encode with `encode`, submit, and turn a validation error into one naming `what`;
    /// the submission's index, to wait for that work alone.
    pub(super) fn submit(
        &self,
        what: &str,
        encode: impl FnOnce(&mut wgpu::CommandEncoder),
    ) -> Result<wgpu::SubmissionIndex> {
        self.validated(what, || {
            let mut enc = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(what) });
            encode(&mut enc);
            self.queue.submit([enc.finish()])
        })
    }

    /// Block until submission `index` has run (all submitted work when `None`).
    pub(super) fn wait(&self, index: Option<wgpu::SubmissionIndex>) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| Error::Render(format!("waiting for the device: {e}")))
    }
}

/// An error unless both sides are at least one pixel (checked before any adapter opens).
pub(super) fn check_nonzero_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::InvalidArgument {
            name: "size",
            reason: format!("{width}x{height}: width and height must be at least 1"),
        });
    }
    Ok(())
}

/// The first adapter found: Vulkan (or Metal) first; GL only when that finds nothing,
/// because probing EGL platforms prints warnings on a machine without a display.
/// WGPU_BACKEND wins. The drivers' probes write to stderr ("error: XDG_RUNTIME_DIR is
/// invalid ..." from the Wayland client on a headless machine): that text is kept back
/// and shown only when no adapter is found.
fn probe_adapter() -> Result<wgpu::Adapter> {
    let options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    };
    let instance = |backends| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        wgpu::Instance::new(desc.with_env())
    };
    let (found, probe_log) = quiet_stderr(|| {
        pollster::block_on(async {
            let mut found = instance(wgpu::Backends::VULKAN | wgpu::Backends::METAL)
                .request_adapter(&options)
                .await;
            if found.is_err() {
                found = instance(wgpu::Backends::GL).request_adapter(&options).await;
            }
            found
        })
    });
    found.map_err(|e| {
        Error::Render(format!(
            "no graphics adapter ({e}); without a GPU install Mesa \
                 (Debian: mesa-vulkan-drivers libvulkan1, or libegl1 libgl1-mesa-dri){}",
            if probe_log.trim().is_empty() {
                String::new()
            } else {
                format!("; the drivers said: {}", probe_log.trim())
            }
        ))
    })
}

/// Held while fd 2 is swapped for a probe.
#[cfg(unix)]
static PROBE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Run `f` with the process's stderr (fd 2) sent to a temporary file; return its result
/// and what was written there. Only the drivers' adapter probe runs under it, briefly.
/// Calls are serialised: fd 2 is one per process, and two renderers set up on two
/// threads at once used to interleave the swaps, which showed one probe's text and left
/// stderr pointing at the other's deleted file.
#[cfg(unix)]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> (T, String) {
    use std::io::Read;
    use std::os::fd::AsRawFd;
    /// Puts the saved descriptor back as fd 2 when dropped, also when `f` panics.
    struct Restore(libc::c_int);
    impl Drop for Restore {
        fn drop(&mut self) {
            // SAFETY: `self.0` is the duplicate of fd 2 this function made and owns.
            unsafe {
                libc::dup2(self.0, 2);
                libc::close(self.0);
            }
        }
    }
    // A probe that panicked has had fd 2 restored by its `Restore`: the lock's data is
    // sound, go on.
    let _probe = PROBE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let path = std::env::temp_dir().join(format!("brickgrasp-probe-{}.log", std::process::id()));
    let Ok(mut file) = std::fs::File::options()
        .create(true)
        .truncate(true)
        .read(true)
        .write(true)
        .open(&path)
    else {
        return (f(), String::new());
    };
    let _ = std::fs::remove_file(&path);
    // SAFETY: plain descriptor calls on fds this function owns (the duplicate of 2 and
    // the open file).
    let saved = unsafe { libc::dup(2) };
    if saved < 0 {
        return (f(), String::new());
    }
    let restore = Restore(saved);
    if unsafe { libc::dup2(file.as_raw_fd(), 2) } < 0 {
        drop(restore);
        return (f(), String::new());
    }
    let out = f();
    drop(restore);
    let mut text = String::new();
    use std::io::Seek;
    if file.seek(std::io::SeekFrom::Start(0)).is_ok() {
        let _ = file.read_to_string(&mut text);
    }
    (out, text)
}

#[cfg(not(unix))]
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> (T, String) {
    (f(), String::new())
}

#[cfg(all(test, unix))]
mod tests {
    #[test]
    fn probe_output_is_kept_back_and_returned() {
        let msg = b"error: XDG_RUNTIME_DIR is invalid or not set in the environment.\n";
        // SAFETY: writes a valid buffer to fd 2.
        let (n, text) =
            super::quiet_stderr(|| unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) });
        assert_eq!(n, msg.len() as isize);
        assert!(text.contains("XDG_RUNTIME_DIR"), "{text:?}");
    }

    /// The identity of the file behind fd 2 (outside any probe).
    fn stderr_file() -> (u64, u64) {
        let _probe = super::PROBE
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // SAFETY: fstat fills the zeroed struct it is given.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::fstat(2, &mut st) }, 0);
        (st.st_dev as u64, st.st_ino as u64)
    }

    #[test]
    fn probes_on_several_threads_keep_their_own_text_and_restore_stderr() {
        let before = stderr_file();
        let texts: Vec<(String, String)> = std::thread::scope(|scope| {
            let probes: Vec<_> = (0..4)
                .map(|k| {
                    scope.spawn(move || {
                        let msg = format!("probe {k} says hello\n");
                        let ((), text) = super::quiet_stderr(|| {
                            // SAFETY: writes a valid buffer to fd 2.
                            unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) };
                            // Long enough that unserialised probes would overlap.
                            std::thread::sleep(std::time::Duration::from_millis(30));
                        });
                        (msg, text)
                    })
                })
                .collect();
            probes
                .into_iter()
                .map(|p| p.join().expect("probe"))
                .collect()
        });
        for (msg, text) in &texts {
            assert_eq!(text, msg);
        }
        assert_eq!(stderr_file(), before, "fd 2 no longer points where it did");
    }

    #[test]
    fn a_probe_that_panics_still_restores_stderr() {
        let before = stderr_file();
        let caught = std::panic::catch_unwind(|| super::quiet_stderr(|| panic!("driver")));
        assert!(caught.is_err());
        assert_eq!(stderr_file(), before, "fd 2 no longer points where it did");
        // The lock is usable again.
        let ((), text) = super::quiet_stderr(|| ());
        assert_eq!(text, "");
    }
}
