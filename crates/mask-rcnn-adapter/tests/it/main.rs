//! Integration tests of hacr-mask-rcnn-adapter, one binary.

mod external;
mod learned;
mod oracle;
mod select;
