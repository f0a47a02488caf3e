//! GPU runner (WGSL twin `shaders/70_piezo.wgsl`).
