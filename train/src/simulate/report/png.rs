//! PNG encoding of the plots with the `png` crate: 8-bit RGB, zlib level 6
//! and no row filter, both set explicitly, so the same pixels always give the
//! same bytes (the same bytes as the hand-written encoder this replaced).

/// The PNG file of a `width` × `height` RGB buffer (row-major, 3 bytes a pixel).
pub fn encode_png_rgb(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    assert_eq!(
        rgb.len(),
        width as usize * 3 * height as usize,
        "RGB buffer is not width × height × 3"
    );
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_deflate_compression(png::DeflateCompression::Level(6));
    encoder.set_filter(png::Filter::NoFilter);
    let mut writer = encoder.write_header().expect("writing into a Vec cannot fail");
    writer
        .write_image_data(rgb)
        .expect("the buffer length was checked against the header");
    writer.finish().expect("writing into a Vec cannot fail");
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Width, height and RGB pixels of one of our PNGs, read with the png crate's decoder.
    pub(crate) fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Rgb, png::BitDepth::Eight)
        );
        rgb.truncate(info.buffer_size());
        (info.width, info.height, rgb)
    }

    #[test]
    fn round_trips_with_identical_bytes() {
        // 3 × 2: red, green, blue / white, black, grey.
        let rgb = [255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255, 0, 0, 0, 128, 128, 128];
        let png = encode_png_rgb(3, 2, &rgb);
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let (w, h, back) = decode_png(&png);
        assert_eq!((w, h), (3, 2));
        assert_eq!(back, rgb);
        assert_eq!(png, encode_png_rgb(3, 2, &rgb));
        // The file ends with IEND and its known CRC-32.
        assert_eq!(&png[png.len() - 8..], b"IEND\xAE\x42\x60\x82");
    }
}
