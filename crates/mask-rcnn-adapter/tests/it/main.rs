//! Integration tests of hacr-mask-rcnn-adapter, one binary.

mod evaluation;
mod external;
mod learned;
mod oracle;
mod regions;
mod segmenter;
mod select;
