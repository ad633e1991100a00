//! Integration tests of hacr-mask-rcnn-adapter, one binary.

mod conv;
mod external;
mod learned;
mod oracle;
mod select;
