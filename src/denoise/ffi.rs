//! The few functions of Open Image Denoise 2's C API that rayfile calls, found in a
//! library loaded at run time, and handles that release what they hold.
//!
//! The types follow OIDN 2's `oidn.h`: handles are opaque pointers, enumerations are C
//! `int`s, sizes are `size_t`. Every call below is to one of these functions with the
//! arguments the header declares; the library reports its failures through
//! `oidnGetDeviceError`, which [`Device::check`] turns into [`LibraryError`]s.

use libloading::Library;
use std::ffi::{CStr, CString, c_char, c_int, c_void};

type Handle = *mut c_void;

/// `OIDN_DEVICE_TYPE_DEFAULT`: the library picks the fastest device it supports.
const DEVICE_TYPE_DEFAULT: c_int = 0;
/// `OIDN_DEVICE_TYPE_CPU`.
pub const DEVICE_TYPE_CPU: c_int = 1;
/// `OIDN_FORMAT_FLOAT3`: three 32-bit floats a pixel.
const FORMAT_FLOAT3: c_int = 3;
/// The oldest library this code speaks to (`major * 10000 + minor * 100 + patch`).
pub const OLDEST_VERSION: c_int = 2_00_00;

/// The library's functions, looked up once.
pub struct Api {
    new_device: unsafe extern "C" fn(c_int) -> Handle,
    commit_device: unsafe extern "C" fn(Handle),
    release_device: unsafe extern "C" fn(Handle),
    get_device_int: unsafe extern "C" fn(Handle, *const c_char) -> c_int,
    set_device_int: unsafe extern "C" fn(Handle, *const c_char, c_int),
    get_device_error: unsafe extern "C" fn(Handle, *mut *const c_char) -> c_int,
    new_buffer: unsafe extern "C" fn(Handle, usize) -> Handle,
    write_buffer: unsafe extern "C" fn(Handle, usize, usize, *const c_void),
    read_buffer: unsafe extern "C" fn(Handle, usize, usize, *mut c_void),
    release_buffer: unsafe extern "C" fn(Handle),
    new_filter: unsafe extern "C" fn(Handle, *const c_char) -> Handle,
    set_filter_image:
        unsafe extern "C" fn(Handle, *const c_char, Handle, c_int, usize, usize, usize, usize, usize),
    set_filter_bool: unsafe extern "C" fn(Handle, *const c_char, bool),
    commit_filter: unsafe extern "C" fn(Handle),
    execute_filter: unsafe extern "C" fn(Handle),
    release_filter: unsafe extern "C" fn(Handle),
    /// Kept loaded for the rest of the process (see [`Api::new`]).
    _library: std::mem::ManuallyDrop<Library>,
}

impl std::fmt::Debug for Api {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Api { .. }")
    }
}

/// A function the library lacks: it is not OIDN 2.
#[derive(Debug, thiserror::Error)]
#[error("it has no function `{0}`")]
pub struct MissingFunction(pub &'static str);

/// Looks `name` up in `library` as a value of type `T`.
///
/// # Safety
/// `T` must be the type of the function of that name.
unsafe fn function<T: Copy>(library: &Library, name: &'static str) -> Result<T, MissingFunction> {
    // SAFETY: the caller vouches for the type; the value is a plain function pointer,
    // valid while the library stays loaded, which it does for the process's life.
    unsafe { library.get::<T>(name) }.map(|s| *s).map_err(|_| MissingFunction(name))
}

impl Api {
    /// The functions of `library`. The library is never unloaded: the CPU device's
    /// thread pool keeps threads in its code after the last device is released.
    pub fn new(library: Library) -> Result<Api, MissingFunction> {
        let l = &library;
        // SAFETY: each type is the one `oidn.h` of OIDN 2 declares for that name.
        let api = unsafe {
            Api {
                new_device: function(l, "oidnNewDevice")?,
                commit_device: function(l, "oidnCommitDevice")?,
                release_device: function(l, "oidnReleaseDevice")?,
                get_device_int: function(l, "oidnGetDeviceInt")?,
                set_device_int: function(l, "oidnSetDeviceInt")?,
                get_device_error: function(l, "oidnGetDeviceError")?,
                new_buffer: function(l, "oidnNewBuffer")?,
                write_buffer: function(l, "oidnWriteBuffer")?,
                read_buffer: function(l, "oidnReadBuffer")?,
                release_buffer: function(l, "oidnReleaseBuffer")?,
                new_filter: function(l, "oidnNewFilter")?,
                set_filter_image: function(l, "oidnSetFilterImage")?,
                set_filter_bool: function(l, "oidnSetFilterBool")?,
                commit_filter: function(l, "oidnCommitFilter")?,
                execute_filter: function(l, "oidnExecuteFilter")?,
                release_filter: function(l, "oidnReleaseFilter")?,
                _library: std::mem::ManuallyDrop::new(library),
            }
        };
        Ok(api)
    }
}

/// An error the library reported: its code and message, and what was being done.
#[derive(Debug, thiserror::Error)]
#[error("{step} failed: {}", self.reason())]
pub struct LibraryError {
    /// What rayfile asked of the library, e.g. "creating the device".
    pub step: &'static str,
    /// The library's error code (`OIDN_ERROR_*`).
    pub code: i32,
    /// The library's message.
    pub message: String,
}

impl LibraryError {
    /// Whether the library ran out of memory.
    pub fn out_of_memory(&self) -> bool {
        self.code == 4
    }

    /// The code's meaning, with the library's message where it says more.
    fn reason(&self) -> String {
        let name = code_name(self.code);
        match self.message.trim() {
            m if m.is_empty() || m.eq_ignore_ascii_case(name) => name.to_string(),
            m => format!("{name} ({m})"),
        }
    }
}

/// The meaning of an `OIDNError` code.
fn code_name(code: i32) -> &'static str {
    match code {
        1 => "an unknown error",
        2 => "an invalid argument",
        3 => "an operation that is not allowed",
        4 => "out of memory",
        5 => "the hardware is not supported",
        6 => "cancelled",
        _ => "an error of a code this program does not know",
    }
}

/// A C string of one of this module's parameter names (which hold no NUL).
fn name(s: &str) -> CString {
    CString::new(s).unwrap_or_default()
}

/// A device of the library, released when dropped.
pub struct Device<'a> {
    api: &'a Api,
    handle: Handle,
}

impl<'a> Device<'a> {
    /// A new device of the type the library prefers, with `threads` worker threads if it
    /// runs on the CPU (None: the library's choice, all cores), committed.
    pub fn new(api: &'a Api, threads: Option<usize>) -> Result<Device<'a>, LibraryError> {
        // SAFETY: a plain call; a null handle is checked for below.
        let handle = unsafe { (api.new_device)(DEVICE_TYPE_DEFAULT) };
        if handle.is_null() {
            // The library keeps the error of a failed creation for the thread.
            return Err(error_of(api, std::ptr::null_mut(), "creating the device").unwrap_or_else(|| {
                LibraryError { step: "creating the device", code: 1, message: "no device".into() }
            }));
        }
        let device = Device { api, handle };
        if let Some(t) = threads
            && device.int("type") == DEVICE_TYPE_CPU
        {
            let t = c_int::try_from(t).unwrap_or(c_int::MAX);
            // SAFETY: a live device and a NUL-terminated name.
            unsafe { (api.set_device_int)(handle, name("numThreads").as_ptr(), t) };
        }
        // SAFETY: a live device.
        unsafe { (api.commit_device)(handle) };
        device.check("creating the device")?;
        Ok(device)
    }

    /// An integer parameter of the device ("type", "version").
    pub fn int(&self, param: &str) -> c_int {
        // SAFETY: a live device and a NUL-terminated name.
        unsafe { (self.api.get_device_int)(self.handle, name(param).as_ptr()) }
    }

    /// The first error since the last check, if any, as an error of `step`.
    pub fn check(&self, step: &'static str) -> Result<(), LibraryError> {
        match error_of(self.api, self.handle, step) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// A buffer of `bytes` bytes on the device, holding `data` if given.
    pub fn buffer(&self, bytes: usize, data: Option<&[f32]>) -> Result<Buffer<'_>, LibraryError> {
        // SAFETY: a live device; a null handle is checked for below.
        let handle = unsafe { (self.api.new_buffer)(self.handle, bytes) };
        self.check("allocating the images")?;
        if handle.is_null() {
            let message = "no buffer was made".to_string();
            return Err(LibraryError { step: "allocating the images", code: 4, message });
        }
        let buffer = Buffer { api: self.api, handle, bytes };
        if let Some(data) = data {
            let size = std::mem::size_of_val(data).min(bytes);
            // SAFETY: `data` holds at least `size` bytes and the buffer `bytes` >= size.
            unsafe { (self.api.write_buffer)(handle, 0, size, data.as_ptr().cast()) };
            self.check("copying the images to the device")?;
        }
        Ok(buffer)
    }

    /// A filter of `kind` ("RT").
    pub fn filter(&self, kind: &str) -> Result<Filter<'_>, LibraryError> {
        // SAFETY: a live device and a NUL-terminated name.
        let handle = unsafe { (self.api.new_filter)(self.handle, name(kind).as_ptr()) };
        self.check("creating the filter")?;
        if handle.is_null() {
            return Err(LibraryError {
                step: "creating the filter",
                code: 1,
                message: format!("no {kind} filter"),
            });
        }
        Ok(Filter { api: self.api, handle })
    }
}

impl Drop for Device<'_> {
    fn drop(&mut self) {
        // SAFETY: the device is live and released once; its buffers and filters borrow
        // it, so they were released before.
        unsafe { (self.api.release_device)(self.handle) };
    }
}

/// The error the library holds for `device` (null: for this thread), if any.
fn error_of(api: &Api, device: Handle, step: &'static str) -> Option<LibraryError> {
    let mut message: *const c_char = std::ptr::null();
    // SAFETY: `device` is live or null, as the function allows; `message` is written
    // with a pointer to a NUL-terminated string or null.
    let code = unsafe { (api.get_device_error)(device, &mut message) };
    if code == 0 {
        return None;
    }
    let message = if message.is_null() {
        String::new()
    } else {
        // SAFETY: non-null, NUL-terminated, valid until the next call to the library.
        unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned()
    };
    Some(LibraryError { step, code, message })
}

/// Memory of a device, released when dropped.
pub struct Buffer<'a> {
    api: &'a Api,
    handle: Handle,
    bytes: usize,
}

impl Buffer<'_> {
    /// Copies the buffer into `out` (as many values as both hold).
    pub fn read(&self, device: &Device, out: &mut [f32]) -> Result<(), LibraryError> {
        let size = std::mem::size_of_val(out).min(self.bytes);
        // SAFETY: `out` has room for `size` bytes and the buffer holds `bytes` >= size.
        unsafe { (self.api.read_buffer)(self.handle, 0, size, out.as_mut_ptr().cast()) };
        device.check("copying the result back")
    }
}

impl Drop for Buffer<'_> {
    fn drop(&mut self) {
        // SAFETY: the buffer is live and released once.
        unsafe { (self.api.release_buffer)(self.handle) };
    }
}

/// A filter of a device, released when dropped.
pub struct Filter<'a> {
    api: &'a Api,
    handle: Handle,
}

impl Filter<'_> {
    /// Sets the image `param` ("color", "albedo", "normal", "output") to `buffer`, read as
    /// `width x height` pixels of three floats, rows one after the other.
    pub fn image(&self, param: &str, buffer: &Buffer, width: usize, height: usize) {
        let pixel = 3 * std::mem::size_of::<f32>();
        // SAFETY: live handles; the buffer holds `width * height * pixel` bytes, which
        // the caller sized it for.
        unsafe {
            (self.api.set_filter_image)(
                self.handle,
                name(param).as_ptr(),
                buffer.handle,
                FORMAT_FLOAT3,
                width,
                height,
                0,
                pixel,
                pixel * width,
            )
        };
    }

    /// Sets the flag `param` ("hdr", "cleanAux").
    pub fn flag(&self, param: &str, value: bool) {
        // SAFETY: a live filter and a NUL-terminated name.
        unsafe { (self.api.set_filter_bool)(self.handle, name(param).as_ptr(), value) };
    }

    /// Commits the parameters and runs the filter, waiting for it to end.
    pub fn run(&self, device: &Device) -> Result<(), LibraryError> {
        // SAFETY: a live filter.
        unsafe { (self.api.commit_filter)(self.handle) };
        device.check("preparing the filter")?;
        // SAFETY: a live, committed filter; its images are live buffers.
        unsafe { (self.api.execute_filter)(self.handle) };
        device.check("denoising")
    }
}

impl Drop for Filter<'_> {
    fn drop(&mut self) {
        // SAFETY: the filter is live and released once.
        unsafe { (self.api.release_filter)(self.handle) };
    }
}
