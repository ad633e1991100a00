//! Integration tests of hacr-mask-rcnn-adapter, one binary.

mod external;
mod oracle;
mod select;
