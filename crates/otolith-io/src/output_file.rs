//! The files the live loop writes as it goes (a `jsonl:PATH` sink, `--record-raw`), opened
//! by one rule that no caller can bypass: a name that exists is never replaced unless asked
//! (`overwrite`, the CLI's `--force`), and then only if it is a regular file — never a folder,
//! a device, a FIFO, a socket or a symbolic link's target.
//!
//! The rule is applied by the open itself, so nothing can change between a check and the
//! open: a new file is created with `O_EXCL` (which also refuses a symbolic link, even a
//! dangling one); a replaced file is opened without following a link (`O_NOFOLLOW`), without
//! waiting for a FIFO's reader (`O_NONBLOCK`, which a regular file ignores) and without
//! truncation, its type read from the open file, and only then emptied.

use std::fs::{File, OpenOptions};
use std::io::ErrorKind;
use std::path::Path;

/// Opens `path` for writing by the module's rule. The error is one line naming the path
/// (the caller puts the option before it).
pub fn create(path: &Path, overwrite: bool) -> Result<File, String> {
    let name = path.display();
    if path.as_os_str().is_empty() {
        return Err("the output file name is empty".into());
    }
    let refuse =
        |kind: &str| format!("{name}: is a {kind}, not a regular file; refusing to replace it");
    let explain = |error: std::io::Error| -> String {
        #[cfg(unix)]
        match error.raw_os_error() {
            Some(libc::ELOOP) => return refuse("symbolic link"),
            Some(libc::ENXIO) => return refuse("FIFO (named pipe)"),
            _ => {}
        }
        match error.kind() {
            ErrorKind::AlreadyExists => {
                format!("{name}: file exists; not replacing it (use --force to overwrite)")
            }
            ErrorKind::IsADirectory => {
                format!("{name}: is a directory (a folder), expected a file name")
            }
            ErrorKind::NotFound => {
                let folder = path
                    .parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .unwrap_or(Path::new("."));
                format!("{name}: folder {} does not exist", folder.display())
            }
            _ => format!("{name}: {error}"),
        }
    };
    let mut options = OpenOptions::new();
    options.write(true);
    if !overwrite {
        return options.create_new(true).open(path).map_err(explain);
    }
    options.create(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
    }
    #[cfg(not(unix))]
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(refuse("symbolic link"));
    }
    let file = options.open(path).map_err(explain)?;
    let file_type = file.metadata().map_err(explain)?.file_type();
    if !file_type.is_file() {
        return Err(if file_type.is_dir() {
            format!("{name}: is a directory (a folder), expected a file name")
        } else {
            refuse(kind_of(&file_type))
        });
    }
    file.set_len(0).map_err(explain)?;
    Ok(file)
}

/// What a file that is not regular is, in the words of the messages.
fn kind_of(file_type: &std::fs::FileType) -> &'static str {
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
        create(&path, false).unwrap().write_all(b"first\n").unwrap();
        let error = create(&path, false).unwrap_err();
        assert!(
            error.ends_with("file exists; not replacing it (use --force to overwrite)"),
            "{error}"
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"first\n",
            "a refused open leaves the file alone"
        );
        create(&path, true).unwrap().write_all(b"2\n").unwrap();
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
        for replace in [false, true] {
            let error = create(&link, replace).unwrap_err();
            assert!(
                error.contains(if replace {
                    "is a symbolic link"
                } else {
                    "file exists"
                }),
                "{error}"
            );
            let error = create(&fifo, replace).unwrap_err();
            assert!(
                error.contains(if replace {
                    "is a FIFO (named pipe)"
                } else {
                    "file exists"
                }),
                "{error}"
            );
            let error = create(&dir, replace).unwrap_err();
            assert!(
                error.contains("is a directory (a folder)") || error.contains("file exists"),
                "{error}"
            );
        }
        let error = create(std::path::Path::new("/dev/null"), true).unwrap_err();
        assert!(error.contains("is a device, not a regular file"), "{error}");
        assert_eq!(
            std::fs::read(&target).unwrap(),
            b"keep",
            "a link's target is never written"
        );
        let error = create(&dir.join("no-such-folder").join("out"), false).unwrap_err();
        assert!(error.contains("does not exist"), "{error}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
