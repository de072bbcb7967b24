//! ROS 2 bags: a directory with `metadata.yaml` (what `ros2 bag record` and the `rosbags`
//! Python package write) and the storage files it names. The `mcap` storage is read, by
//! [`McapSource`] over the files in the order the metadata lists them; the `sqlite3`
//! storage (`.db3`) is refused by name, as are bags compressed file by file or message by
//! message (`ros2 bag decompress` turns them into plain ones).

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

use crate::error::VideoError;
use crate::mcap_source::{McapSource, RecordingOptions};

/// Largest `metadata.yaml` read (bytes).
pub const MAX_METADATA_BYTES: u64 = 16 << 20;

/// Whether `path` is a ROS 2 bag directory: a directory holding `metadata.yaml`.
pub fn is_bag(path: &Path) -> bool {
    path.is_dir() && path.join("metadata.yaml").is_file()
}

/// What a bag's `metadata.yaml` says of its storage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMetadata {
    /// `mcap`, `sqlite3`, ...
    pub storage_identifier: String,
    /// The storage files, relative to the bag's directory.
    pub relative_file_paths: Vec<String>,
    /// `""`, `FILE` or `MESSAGE`.
    pub compression_mode: String,
    /// `""` or `zstd`.
    pub compression_format: String,
}

impl BagMetadata {
    /// Parses the text of a `metadata.yaml` (its `rosbag2_bagfile_information` mapping).
    ///
    /// ```
    /// let text = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  \
    ///             relative_file_paths:\n    - run_0.mcap\n  compression_mode: ''\n";
    /// let meta = vservo_video::ros_bag::BagMetadata::parse(text).unwrap();
    /// assert_eq!((meta.storage_identifier.as_str(), meta.relative_file_paths.len()), ("mcap", 1));
    /// ```
    pub fn parse(text: &str) -> Result<Self, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let info = docs.first().map(|d| &d["rosbag2_bagfile_information"]).ok_or("empty file")?;
        if !matches!(info, Yaml::Hash(_)) {
            return Err("no rosbag2_bagfile_information mapping".into());
        }
        let text = |key: &str| match &info[key] {
            Yaml::String(s) => s.clone(),
            _ => String::new(),
        };
        let storage_identifier = text("storage_identifier");
        if storage_identifier.is_empty() {
            return Err("rosbag2_bagfile_information.storage_identifier is missing".into());
        }
        let relative_file_paths = match &info["relative_file_paths"] {
            Yaml::Array(items) => items
                .iter()
                .map(|i| i.as_str().map(str::to_string).ok_or("relative_file_paths holds a non-string"))
                .collect::<Result<Vec<_>, _>>()?,
            _ => Vec::new(),
        };
        Ok(Self {
            storage_identifier,
            relative_file_paths,
            compression_mode: text("compression_mode"),
            compression_format: text("compression_format"),
        })
    }
}

/// The MCAP files of a bag directory, after checking its storage: those `metadata.yaml`
/// lists, or, when it lists none, every `.mcap` file of the directory in name order.
pub fn bag_files(dir: &Path) -> crate::Result<Vec<PathBuf>> {
    let meta_path = dir.join("metadata.yaml");
    let fail = |what: String| VideoError::Recording {
        input: dir.display().to_string(),
        topic: None,
        message: None,
        offset: None,
        what,
    };
    let file =
        std::fs::File::open(&meta_path).map_err(|e| VideoError::io(meta_path.display().to_string(), e))?;
    let mut text = String::new();
    std::io::Read::read_to_string(&mut std::io::Read::take(file, MAX_METADATA_BYTES), &mut text)
        .map_err(|e| VideoError::io(meta_path.display().to_string(), e))?;
    let meta = BagMetadata::parse(&text).map_err(|e| fail(format!("metadata.yaml: {e}")))?;
    match meta.storage_identifier.as_str() {
        "mcap" => {}
        "sqlite3" => {
            return Err(fail(
                "the bag's storage is sqlite3 (.db3), which vservo does not read; convert it to mcap \
                 (`ros2 bag convert`, or `rosbags-convert`)"
                    .into(),
            ))
        }
        other => return Err(fail(format!("storage {other:?} is not supported (mcap)"))),
    }
    if !meta.compression_mode.is_empty() && !meta.compression_mode.eq_ignore_ascii_case("none") {
        return Err(fail(format!(
            "the bag is compressed by {} ({}), which vservo does not read; `ros2 bag decompress` it \
             (mcap's own chunk compression is read)",
            meta.compression_mode, meta.compression_format
        )));
    }
    let mut files: Vec<PathBuf> = meta.relative_file_paths.iter().map(|p| dir.join(p)).collect();
    if files.is_empty() {
        let entries = std::fs::read_dir(dir).map_err(|e| VideoError::io(dir.display().to_string(), e))?;
        files = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("mcap")))
            .collect();
        files.sort();
    }
    if files.is_empty() {
        return Err(fail("metadata.yaml names no storage file and the directory has no .mcap file".into()));
    }
    if let Some(missing) = files.iter().find(|p| !p.is_file()) {
        return Err(fail(format!("{} (named by metadata.yaml) is not there", missing.display())));
    }
    Ok(files)
}

/// Opens a bag directory's image topic as a frame source.
pub fn open_bag(dir: &Path, options: &RecordingOptions) -> crate::Result<McapSource> {
    let files = bag_files(dir)?;
    McapSource::open_files(&dir.display().to_string(), files, options)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sqlite_and_compressed_bags_are_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("vservo-bag-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |body: &str| std::fs::write(dir.join("metadata.yaml"), body).unwrap();
        write(
            "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  relative_file_paths: [a.db3]\n",
        );
        let e = bag_files(&dir).unwrap_err().to_string();
        assert!(e.contains("sqlite3") && e.contains("mcap"), "{e}");
        write("rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [a.mcap.zstd]\n  compression_mode: FILE\n  compression_format: zstd\n");
        let e = bag_files(&dir).unwrap_err().to_string();
        assert!(e.contains("FILE") && e.contains("decompress"), "{e}");
        write(
            "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [gone.mcap]\n",
        );
        assert!(bag_files(&dir).unwrap_err().to_string().contains("gone.mcap"));
        write("not: [a bag");
        assert!(bag_files(&dir).unwrap_err().to_string().contains("metadata.yaml"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    proptest! {
        #[test]
        fn arbitrary_metadata_never_panics(text in "\\PC{0,300}") {
            let _ = BagMetadata::parse(&text);
            let _ = BagMetadata::parse(&format!("rosbag2_bagfile_information:\n  {text}"));
        }
    }
}
