//! openpi's wire encoding: msgpack with numpy arrays as `openpi_client.msgpack_numpy` packs them.
//! Top-level keys are msgpack str; an array is a map whose keys are msgpack **bin**
//! (`__ndarray__`, `data`, `dtype`, `shape`), with C-order bytes and an explicit-byte-order dtype
//! string (`|u1`, `<f4`, `<f8`). A map with str keys instead is not decoded as an array by
//! openpi's server, so the distinction matters.

use rmpv::Value;

#[derive(Debug, thiserror::Error)]
pub enum WireError {
    #[error("not a msgpack message: {0}")]
    Decode(String),
    #[error("{0}")]
    Shape(String),
}

/// A numpy array as it travels: dtype string, shape and raw C-order bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    pub dtype: String,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

impl NdArray {
    pub fn u8(shape: Vec<usize>, data: Vec<u8>) -> Self {
        NdArray { dtype: "|u1".into(), shape, data }
    }

    pub fn f64(shape: Vec<usize>, values: &[f64]) -> Self {
        NdArray { dtype: "<f8".into(), shape, data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    pub fn f32(shape: Vec<usize>, values: &[f64]) -> Self {
        NdArray { dtype: "<f4".into(), shape, data: values.iter().flat_map(|v| (*v as f32).to_le_bytes()).collect() }
    }

    pub fn to_value(&self) -> Value {
        let bin = |s: &str| Value::Binary(s.as_bytes().to_vec());
        Value::Map(vec![
            (bin("__ndarray__"), Value::Boolean(true)),
            (bin("data"), Value::Binary(self.data.clone())),
            (bin("dtype"), Value::String(self.dtype.clone().into())),
            (bin("shape"), Value::Array(self.shape.iter().map(|&n| Value::from(n as u64)).collect())),
        ])
    }

    /// The array a value encodes, or `None` if it is not one.
    pub fn from_value(value: &Value) -> Option<Result<NdArray, WireError>> {
        let entries = value.as_map()?;
        // bin keys only: openpi's decoder leaves a map with str keys alone.
        let field = |name: &str| {
            entries.iter().find(|(k, _)| matches!(k, Value::Binary(b) if b == name.as_bytes())).map(|(_, v)| v)
        };
        field("__ndarray__")?;
        let bad = |what: &str| WireError::Shape(format!("malformed ndarray: {what}"));
        Some((|| {
            let data = field("data").and_then(Value::as_slice).ok_or_else(|| bad("no data bytes"))?.to_vec();
            let dtype = field("dtype").and_then(Value::as_str).ok_or_else(|| bad("no dtype"))?.to_string();
            let shape = field("shape")
                .and_then(Value::as_array)
                .ok_or_else(|| bad("no shape"))?
                .iter()
                .map(|d| {
                    d.as_u64().map(|d| d as usize).ok_or_else(|| bad("shape entries must be non-negative integers"))
                })
                .collect::<Result<Vec<_>, _>>()?;
            let a = NdArray { dtype, shape, data };
            if a.element_size()? * a.len() != a.data.len() {
                return Err(bad(&format!("{} bytes for shape {:?} of {}", a.data.len(), a.shape, a.dtype)));
            }
            Ok(a)
        })())
    }

    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn element_size(&self) -> Result<usize, WireError> {
        self.dtype
            .get(2..)
            .and_then(|n| n.parse().ok())
            .filter(|_| self.dtype.len() >= 3 && "<>|=".contains(&self.dtype[..1]))
            .ok_or_else(|| WireError::Shape(format!("unsupported dtype '{}'", self.dtype)))
    }

    /// The values as f64, from any float, signed or unsigned integer dtype of either byte order.
    pub fn to_f64(&self) -> Result<Vec<f64>, WireError> {
        let size = self.element_size()?;
        let big = self.dtype.starts_with('>');
        let kind = self.dtype.as_bytes()[1];
        let unsupported = || WireError::Shape(format!("cannot read dtype '{}' as numbers", self.dtype));
        self.data
            .chunks_exact(size)
            .map(|c| {
                let mut b = [0u8; 8];
                if big {
                    b[..size].copy_from_slice(c);
                    b[..size].reverse();
                } else {
                    b[..size].copy_from_slice(c);
                }
                Ok(match (kind, size) {
                    (b'f', 4) => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
                    (b'f', 8) => f64::from_le_bytes(b),
                    (b'u', _) => u64::from_le_bytes(b) as f64,
                    (b'i', _) => {
                        let shift = 64 - 8 * size as u32;
                        ((i64::from_le_bytes(b) << shift) >> shift) as f64
                    }
                    (b'b', 1) => b[0] as f64,
                    _ => return Err(unsupported()),
                })
            })
            .collect()
    }
}

/// A map with msgpack str keys, as openpi's requests and responses are.
pub fn map(entries: Vec<(&str, Value)>) -> Value {
    Value::Map(entries.into_iter().map(|(k, v)| (Value::String(k.into()), v)).collect())
}

/// The value at str key `key` of a map.
pub fn get<'a>(value: &'a Value, key: &str) -> Option<&'a Value> {
    value.as_map()?.iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v)
}

/// The array at `key`, with an error naming the key when it is missing or not an array.
pub fn array(value: &Value, key: &str) -> Result<NdArray, WireError> {
    let v = get(value, key).ok_or_else(|| WireError::Shape(format!("the response has no '{key}'")))?;
    NdArray::from_value(v).ok_or_else(|| WireError::Shape(format!("'{key}' is not a numpy array")))?
}

pub fn encode(value: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, value).expect("writing to a Vec cannot fail");
    out
}

pub fn decode(bytes: &[u8]) -> Result<Value, WireError> {
    let mut r = bytes;
    let v = rmpv::decode::read_value(&mut r).map_err(|e| WireError::Decode(e.to_string()))?;
    if !r.is_empty() {
        return Err(WireError::Decode(format!("{} bytes after the message", r.len())));
    }
    Ok(v)
}

/// The keys, dtypes and shapes of a message, for logs and error messages.
pub fn describe(value: &Value) -> String {
    match value {
        Value::Map(entries) => {
            if let Some(Ok(a)) = NdArray::from_value(value) {
                return format!("{}{:?}", a.dtype, a.shape);
            }
            let inner: Vec<String> = entries
                .iter()
                .map(|(k, v)| format!("{}: {}", k.as_str().map_or_else(|| k.to_string(), str::to_string), describe(v)))
                .collect();
            format!("{{{}}}", inner.join(", "))
        }
        Value::String(_) => "str".into(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Golden vectors from openpi's `msgpack_numpy` with msgpack 1.1.0 (research notes §1.4).
    #[test]
    fn encodes_as_openpi_msgpack_numpy_does() {
        assert_eq!(hex(&encode(&map(vec![]))), "80");
        let img = NdArray::u8(vec![2, 2, 1], vec![1, 2, 3, 4]);
        assert_eq!(
            hex(&encode(&img.to_value())),
            "84c40b5f5f6e6461727261795f5fc3c40464617461c40401020304c4056474797065a37c7531c405736861706593020201"
        );
        let f = NdArray::f64(vec![2], &[0.5, -1.0]);
        assert_eq!(
            hex(&encode(&f.to_value())),
            "84c40b5f5f6e6461727261795f5fc3c40464617461c410000000000000e03f000000000000f0bfc4056474797065a33c6638c40573686170659102"
        );
        assert_eq!(hex(&encode(&map(vec![("prompt", Value::from("pick"))]))), "81a670726f6d7074a47069636b");
    }

    #[test]
    fn decodes_arrays_of_either_float_width_and_byte_order() {
        let f32s = NdArray::f32(vec![1, 2], &[0.25, -1.0]);
        assert_eq!(hex(&f32s.data), "0000803e000080bf");
        let back = NdArray::from_value(&decode(&encode(&f32s.to_value())).unwrap()).unwrap().unwrap();
        assert_eq!(back.to_f64().unwrap(), [0.25, -1.0]);
        let big = NdArray { dtype: ">f8".into(), shape: vec![1], data: 2.5f64.to_be_bytes().to_vec() };
        assert_eq!(big.to_f64().unwrap(), [2.5]);
        let ints = NdArray { dtype: "<i2".into(), shape: vec![2], data: vec![0xff, 0xff, 3, 0] };
        assert_eq!(ints.to_f64().unwrap(), [-1.0, 3.0]);
        // str keys are not an array to openpi, and not to us.
        let str_keys = map(vec![("__ndarray__", Value::Boolean(true))]);
        assert!(NdArray::from_value(&str_keys).is_none());
        let short = NdArray { dtype: "<f8".into(), shape: vec![2], data: vec![0; 8] };
        assert!(NdArray::from_value(&short.to_value()).unwrap().is_err());
        assert_eq!(
            describe(&map(vec![
                ("a", NdArray::u8(vec![2, 2, 1], vec![1, 2, 3, 4]).to_value()),
                ("p", Value::from("x"))
            ])),
            "{a: |u1[2, 2, 1], p: str}"
        );
    }
}
