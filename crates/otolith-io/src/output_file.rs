//! The files the live loop writes as it goes (a `jsonl:PATH` sink, `--record-raw`), opened
//! by one rule that no caller can bypass: a name that exists is never replaced unless asked
//! (`overwrite`, the CLI's `--force`), and then only if it is a regular file — never a folder,
//! a device, a FIFO, a socket or a symbolic link's target.
//!
//! On Unix the rule is applied by the open itself, so nothing can change between a check and
//! the open: a new file is created with `O_EXCL` (which also refuses a symbolic link, even a
//! dangling one); a replaced file is opened without following a link (`O_NOFOLLOW`), without
//! waiting for a FIFO's reader (`O_NONBLOCK`, which a regular file ignores), without becoming
//! a controlling terminal (`O_NOCTTY`) and without truncation, its type read from the open
//! file, and only then emptied. The path's type is also looked at before the open, so that a
//! device or FIFO is not even opened in the usual case (an open can have effects: a tty's
//! lines, a watchdog), and to word a refusal; the open decides. Elsewhere the link test
//! comes before the open.

use std::fs::{File, OpenOptions};
use std::io::ErrorKind;
use std::path::Path;

/// Opens `path` for writing by the module's rule. The error is one line naming `what` (the
/// option that gave the path, `--sink`) and the path.
pub fn create(path: &Path, overwrite: bool, what: &str) -> Result<File, String> {
    let name = format!("{what} {}", path.display());
    if path.as_os_str().is_empty() {
        return Err(format!("{what}: the output file name is empty"));
    }
    // What is at the path now, in the words of a refusal (None: nothing, or a regular file).
    let refusal_now = || refusal(&name, &std::fs::symlink_metadata(path).ok()?.file_type());
    let explain = |error: std::io::Error| -> String {
        if error.kind() == ErrorKind::NotFound {
            let folder = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            return format!("{name}: folder {} does not exist", folder.display());
        }
        // `O_EXCL`'s refusal, `O_NOFOLLOW`'s (ELOOP), a socket's or a FIFO without a reader
        // (ENXIO), a folder: said by what is there.
        if let Some(refusal) = refusal_now() {
            return refusal;
        }
        if error.kind() == ErrorKind::AlreadyExists {
            return format!("{name}: file exists; not replacing it (use --force to overwrite)");
        }
        format!("{name}: {error}")
    };
    let mut options = OpenOptions::new();
    options.write(true);
    if !overwrite {
        return options.create_new(true).open(path).map_err(explain);
    }
    if let Some(refusal) = refusal_now() {
        return Err(refusal);
    }
    options.create(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_NOCTTY);
    }
    let file = options.open(path).map_err(explain)?;
    if let Some(refusal) = refusal(&name, &file.metadata().map_err(explain)?.file_type()) {
        return Err(refusal);
    }
    file.set_len(0).map_err(explain)?;
    Ok(file)
}

/// The refusal of `name` (the option and the path) when what is there, of `file_type`, is
/// not a regular file; `None` for a regular file.
fn refusal(name: &str, file_type: &std::fs::FileType) -> Option<String> {
    if file_type.is_file() {
        None
    } else if file_type.is_dir() {
        Some(format!(
            "{name}: is a directory (a folder), expected a file name"
        ))
    } else {
        Some(format!(
            "{name}: is a {}, not a regular file; refusing to replace it",
            kind_of(file_type)
        ))
    }
}

/// What a file that is not regular is, in the words of the messages.
fn kind_of(file_type: &std::fs::FileType) -> &'static str {
    if file_type.is_symlink() {
        return "symbolic link";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return "FIFO (named pipe)";
        }
        if file_type.is_socket() {
            return "socket";
        }
    }
    let _ = file_type;
    "device"
}

#[cfg(all(test, unix))]
mod tests {
    use super::create;
    use std::io::Write;

    fn folder(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("otolith-output-file-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).unwrap();
        dir
    }

    #[test]
    fn a_new_file_is_created_and_an_existing_one_replaced_only_when_asked() {
        let dir = folder("regular");
        let path = dir.join("out.jsonl");
        create(&path, false, "--sink")
            .unwrap()
            .write_all(b"first\n")
            .unwrap();
        let error = create(&path, false, "--sink").unwrap_err();
        assert!(
            error.ends_with("file exists; not replacing it (use --force to overwrite)"),
            "{error}"
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"first\n",
            "a refused open leaves the file alone"
        );
        create(&path, true, "--sink")
            .unwrap()
            .write_all(b"2\n")
            .unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"2\n",
            "a replaced file is emptied first"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn links_fifos_devices_and_folders_are_never_replaced() {
        let dir = folder("special");
        let target = dir.join("target");
        std::fs::write(&target, b"keep").unwrap();
        let link = dir.join("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let fifo = dir.join("fifo");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let device = std::path::Path::new("/dev/null");
        for overwrite in [false, true] {
            for (path, says) in [
                (&link, "is a symbolic link, not a regular file"),
                (&fifo, "is a FIFO (named pipe), not a regular file"),
                (&dir, "is a directory (a folder), expected a file name"),
                (&device.to_path_buf(), "is a device, not a regular file"),
            ] {
                let error = create(path, overwrite, "--sink").unwrap_err();
                assert!(
                    error.starts_with(&format!("--sink {}: ", path.display()))
                        && error.contains(says),
                    "{error}"
                );
            }
        }
        assert_eq!(
            std::fs::read(&target).unwrap(),
            b"keep",
            "a link's target is never written"
        );
        let error = create(&dir.join("no-such-folder").join("out"), false, "--sink").unwrap_err();
        assert!(error.contains("does not exist"), "{error}");
        assert_eq!(
            create(std::path::Path::new(""), true, "--sink").unwrap_err(),
            "--sink: the output file name is empty"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
